"""The CDM rule table: read, evaluate, replace (admin)."""

from __future__ import annotations

from fastapi import APIRouter

from cloud.api.common import engine_answer, errors
from cloud.api.deps import AdminDep, AnyRoleDep, AuthFirstRoute, ServicesDep
from cloud.api.schemas import CdmRulesIn, CdmRulesOut, EvaluateIn, EvaluateOut
from cloud.decide.cdm import RuleTable

router = APIRouter(prefix="/cdm", tags=["cdm"], route_class=AuthFirstRoute)


def _out(table: RuleTable) -> CdmRulesOut:
    return CdmRulesOut.model_validate({"version": table.version, "rules": table.to_wire()})


@router.get("/rules", responses=errors(401, 403), summary="The current CDM table and its version")
async def get_rules(_: AnyRoleDep, services: ServicesDep) -> CdmRulesOut:
    return _out(services.engine.rules)


@router.put(
    "/rules",
    responses=errors(401, 403, 503),
    summary="Replace the CDM table (admin); every cell must be filled",
)
async def put_rules(body: CdmRulesIn, principal: AdminDep, services: ServicesDep) -> CdmRulesOut:
    """Stored as a new version (recorded as the caller's); every cell's instruction is
    re-derived with it. A table with a cell below its floor (incidental contact not danger,
    the dangerous_observation or fail column below the paper's) is refused (422 naming the
    row and column). The dashboard's editor calls this same function."""
    table = RuleTable.from_wire(0, body.rules.model_dump(mode="json"))
    stored = await engine_answer(
        services, services.engine.replace_rules(table.rules, actor=principal.name)
    )
    return _out(stored)


@router.post("/evaluate", responses=errors(401), summary="The level the current table gives")
async def evaluate(body: EvaluateIn, _: AnyRoleDep, services: ServicesDep) -> EvaluateOut:
    table = services.engine.rules
    return EvaluateOut(level=table.level(body.safety, body.contact), rules_version=table.version)
