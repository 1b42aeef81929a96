"""``hrc opcua``: an OPC UA server next to the robot (docs/opcua.md).

It combines the cloud's instruction (``shared.robot_client``) and the edge's guard
(``shared.guard``) per cell into one set of variables a PLC reads: ``state`` is the pure
combination (no I/O), ``users`` the password file, ``server`` the asyncua address space and
the update loop.
"""
