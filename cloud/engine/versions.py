"""The CDM rules and planner versions an engine starts with (stored ones, else the paper's),
stored first when missing.

A stored table with a cell below its floor (stored before the floors existed) is never
decided with: a corrected copy (those cells raised to their floor) is stored as the next
version and used, and the correction is logged.
"""

from __future__ import annotations

import logging

from cloud.decide import id3
from cloud.decide.cdm import PAPER_RULES, RuleTable, softened
from cloud.decide.planner import TABLE_V, Planner
from cloud.store import Store

__all__ = ["load_versions"]

log = logging.getLogger(__name__)


def load_versions(store: Store) -> tuple[RuleTable, Planner]:
    stored_rules = store.latest_rules()
    stored_planner = store.latest_planner()
    rules, planner, store_rules = RuleTable(1, PAPER_RULES), Planner.trained(1, TABLE_V), True
    if stored_rules is not None:
        parsed = RuleTable.parse_wire(stored_rules.rules)
        bad = softened(parsed)
        if bad:
            rules = RuleTable(stored_rules.version + 1, RuleTable.hardened(parsed))
            log.error(
                "CDM rules version %d had cells below their floor at %s; stored the "
                "corrected table as version %d",
                stored_rules.version,
                [f"{c.value}/{s.value}" for c, s in bad],
                rules.version,
            )
        else:
            rules, store_rules = RuleTable(stored_rules.version, parsed), False
    if stored_planner is not None:
        planner = Planner(
            stored_planner.version,
            tuple(Planner.examples_from_wire(stored_planner.examples)),
            id3.from_wire(stored_planner.tree),
        )
    with store.transaction() as conn:
        if store_rules:
            store.add_rules(conn, rules.version, rules.to_wire())
        if stored_planner is None:
            store.add_planner(
                conn, planner.version, planner.examples_wire(), id3.to_wire(planner.tree)
            )
    return rules, planner
