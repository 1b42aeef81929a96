"""The pure rules, no I/O: ``cdm`` (P2's Central Decision Maker), ``id3`` (the generic
decision tree), ``planner`` (P1's ID3 planner on table V) and ``decision`` (a cell's state and
configuration to the robot's instruction). They import the ground floor only."""
