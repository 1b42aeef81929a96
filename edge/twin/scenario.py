"""Scenarios: which behaviours follow each other in a recording.

- ``production``: P1's five actions in random order, never one twice in a row;
- ``daily``: the NTU-like daily actions (``stand_up`` only after ``sit_down``, which it always
  follows);
- ``safety``: P2's states in shuffled rounds (the camera faults and occlusion only when
  there are cameras);
- ``contact``: pushes and hits on links 5 and 6 in shuffled rounds, a third
  of them near misses (contact-free windows from the same motions);
- ``mixed``: production actions with safety and contact episodes between them.

Each next behaviour starts from where the last one ended; every draw comes from the
scenario's generator.
"""

from __future__ import annotations

import numpy as np

from edge.errors import TwinError
from edge.twin.behaviours.assembly import ASSEMBLY
from edge.twin.behaviours.base import Behaviour, Ctx
from edge.twin.behaviours.contact import Hit, Push
from edge.twin.behaviours.daily import DAILY, SitDown, StandUp
from edge.twin.behaviours.safety import SAFETY, CameraFaultBehaviour, Occlusion

__all__ = ["BEHAVIOURS", "SCENARIOS", "Scenario"]

SCENARIOS = ("production", "safety", "contact", "daily", "mixed")


def _menu() -> dict[str, tuple[type[Behaviour], dict]]:
    from edge.twin.behaviours.safety import (
        DangerousObservation,
        Interaction,
        Leave,
        Observation,
        Passing,
    )

    menu: dict[str, tuple[type[Behaviour], dict]] = {}
    menu.update({a.value: (cls, {}) for a, cls in ASSEMBLY.items()})
    menu.update({a.value: (cls, {}) for a, cls in DAILY.items()})
    menu.update(
        {
            "passing": (Passing, {}),
            "observation": (Observation, {}),
            "dangerous_observation": (DangerousObservation, {}),
            "interaction": (Interaction, {}),
            "leave": (Leave, {}),
            "camera_fault": (CameraFaultBehaviour, {}),
            "occlusion": (Occlusion, {}),
        }
    )
    for link in (5, 6):
        menu[f"push{link}"] = (Push, {"link": link})
        menu[f"hit{link}"] = (Hit, {"link": link})
        menu[f"push{link}_miss"] = (Push, {"link": link, "miss": True})
        menu[f"hit{link}_miss"] = (Hit, {"link": link, "miss": True})
    return menu


#: Every behaviour by name (``TwinConfig.script`` plays some in order before the scenario).
BEHAVIOURS: dict[str, tuple[type[Behaviour], dict]] = _menu()


class Scenario:
    """Draws the behaviours of one recording, one at a time (``next``)."""

    def __init__(
        self,
        kind: str,
        ctx: Ctx,
        rng: np.random.Generator,
        cameras: int,
        script: tuple[str, ...] = (),
    ) -> None:
        if kind not in SCENARIOS:
            raise TwinError(f"scenario: expected one of {list(SCENARIOS)}, got {kind!r}")
        unknown = [name for name in script if name not in BEHAVIOURS]
        if unknown:
            raise TwinError(f"script: unknown behaviour(s) {unknown}; known: {sorted(BEHAVIOURS)}")
        self.kind, self.ctx, self.rng, self.cameras = kind, ctx, rng, cameras
        self._script = list(script)
        self._queue: list[tuple[type[Behaviour], dict]] = []
        self._last: type[Behaviour] | None = None

    def next(self, start: np.ndarray) -> Behaviour:
        """The next behaviour, starting from pose ``start``: the script's first, then drawn."""
        if self._script:
            cls, kwargs = BEHAVIOURS[self._script.pop(0)]
            if cls in (CameraFaultBehaviour, Occlusion):
                kwargs = {**kwargs, "cameras": self.cameras}
        else:
            cls, kwargs = self._draw()
        self._last = cls
        return cls(self.ctx, start, self.rng, **kwargs)

    def _draw(self) -> tuple[type[Behaviour], dict]:
        kind = self.kind
        if kind == "mixed":
            r = self.rng.random()
            kind = "production" if r < 0.6 else ("safety" if r < 0.85 else "contact")
        return getattr(self, f"_{kind}")()

    def _pick(self, options: list[type[Behaviour]]) -> type[Behaviour]:
        choices = [c for c in options if c is not self._last] or options
        return choices[int(self.rng.integers(len(choices)))]

    def _production(self):
        return self._pick(list(ASSEMBLY.values())), {}

    def _daily(self):
        if self._last is SitDown:
            return StandUp, {}
        return self._pick([c for c in DAILY.values() if c is not StandUp]), {}

    def _rounds(self, menu: list[tuple[type[Behaviour], dict]]):
        if not self._queue:
            order = self.rng.permutation(len(menu))
            self._queue = [menu[i] for i in order]
        return self._queue.pop(0)

    def _safety(self):
        menu = [(c, {}) for c in SAFETY if c not in (CameraFaultBehaviour, Occlusion)]
        if self.cameras:
            menu += [(c, {"cameras": self.cameras}) for c in (CameraFaultBehaviour, Occlusion)]
        if self.kind == "mixed":
            return menu[int(self.rng.integers(len(menu)))]
        return self._rounds(menu)

    def _contact(self):
        menu: list[tuple[type[Behaviour], dict]] = []
        for link in (5, 6):
            menu += [
                (Push, {"link": link}),
                (Push, {"link": link}),
                (Hit, {"link": link}),
                (Hit, {"link": link}),
            ]
            menu += [(Push, {"link": link, "miss": True}), (Hit, {"link": link, "miss": True})]
        if self.kind == "mixed":
            return menu[int(self.rng.integers(len(menu)))]
        return self._rounds(menu)
