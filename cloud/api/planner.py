"""The ID3 planner: its tree, its examples (replace = retrain, admin), and decisions."""

from __future__ import annotations

from fastapi import APIRouter

from cloud.api.common import engine_answer, errors
from cloud.api.deps import AdminDep, AnyRoleDep, AuthFirstRoute, ServicesDep
from cloud.api.schemas import (
    DecideIn,
    DecideOut,
    PathStep,
    PlannerExamplesIn,
    PlannerTreeOut,
)
from cloud.decide import id3
from cloud.decide.planner import Planner

router = APIRouter(prefix="/planner", tags=["planner"], route_class=AuthFirstRoute)


def _out(planner: Planner) -> PlannerTreeOut:
    return PlannerTreeOut.model_validate(
        {
            "version": planner.version,
            "examples": planner.examples_wire(),
            "tree": id3.to_wire(planner.tree),
        }
    )


@router.get("/tree", responses=errors(401, 403), summary="The current tree, its examples, version")
async def get_tree(_: AnyRoleDep, services: ServicesDep) -> PlannerTreeOut:
    return _out(services.engine.planner)


@router.put(
    "/examples",
    responses=errors(401, 403, 503),
    summary="Replace the planner's examples and retrain (admin)",
)
async def put_examples(
    body: PlannerExamplesIn, principal: AdminDep, services: ServicesDep
) -> PlannerTreeOut:
    """Stored as a new version (recorded as the caller's). The dashboard's editor calls this
    same function."""
    examples = [id3.Example(e.features.model_dump(), e.decision.value) for e in body.examples]
    planner = await engine_answer(
        services, services.engine.replace_examples(examples, actor=principal.name)
    )
    return _out(planner)


@router.post("/decide", responses=errors(401), summary="The plan the current tree gives")
async def decide(body: DecideIn, _: AnyRoleDep, services: ServicesDep) -> DecideOut:
    planner = services.engine.planner
    features = body.features.model_dump(exclude_none=True)
    decision, path = planner.decide(features)
    return DecideOut(
        decision=decision,
        path=[PathStep(attribute=s.attribute, value=s.value, matched=s.matched) for s in path],
        tree_version=planner.version,
    )
