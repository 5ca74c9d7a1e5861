"""Colours and labels shared by every picture and video, so a state looks the same everywhere.

Robot identity (and its Voronoi region) uses :func:`trussim.render.figures.robot_colour`;
state-machine states use the palettes here, indexed by the integer codes of
:data:`trussim.controllers.messages.ASSEMBLER_CODES` / ``DELIVERER_CODES``.
"""

from __future__ import annotations

from matplotlib.colors import to_rgba

from trussim.controllers.messages import (
    ASSEMBLER_CODES,
    DELIVERER_CODES,
    AssemblerState,
    DelivererState,
)
from trussim.render.figures import robot_colour

ASSEMBLER_STATE_COLOURS: dict[AssemblerState, str] = {
    AssemblerState.IDLE: "#9e9e9e",
    AssemblerState.WAITING: "#f4c430",
    AssemblerState.MOVING_ASSEMBLY: "#3a86ff",
    AssemblerState.ASSEMBLING: "#2dc653",
    AssemblerState.MOVING_DISASSEMBLY: "#9d4edd",
    AssemblerState.DISASSEMBLING: "#e63946",
}
DELIVERER_STATE_COLOURS: dict[DelivererState, str] = {
    DelivererState.IDLE: "#9e9e9e",
    DelivererState.TO_SOURCE: "#ff8c42",
    DelivererState.TO_TARGET: "#00c2d1",
    DelivererState.TO_ASSEMBLY: "#ff4fa3",
    DelivererState.TO_PICKUP: "#8d6e63",
    DelivererState.PICKING: "#6a4c93",
}
_LABELS = {
    "IDLE": "idle", "WAITING": "waiting", "MOVING_ASSEMBLY": "to slot",
    "ASSEMBLING": "assembling", "MOVING_DISASSEMBLY": "to removal",
    "DISASSEMBLING": "disassembling", "ToSOURCE": "to depot", "ToTARGET": "to target",
    "ToASSEMBLY": "to assembler", "ToPICKUP": "to pickup", "PICKING": "picking",
}
UNKNOWN_STATE = "#000000"
GHOST_RGBA = (0.55, 0.85, 1.0, 0.25)
"""Not-yet-built hubs, drawn at their designed poses."""
GHOST_LINE_RGBA = (0.6, 0.88, 1.0, 0.45)
"""Not-yet-built links (lines between their ends)."""
CARRIED_RGBA = (1.0, 0.85, 0.1, 0.45)
"""Halo around a part on a deliverer's cradle (ledger status 1)."""
HELD_RGBA = (1.0, 0.2, 0.85, 0.45)
"""Halo around a part in an assembler's hand (ledger status 2)."""
REMOVE_HEX = "#c0392b"
"""A part still to come out of the structure (reconfiguration), in every picture."""
REMOVE_RGBA = (0.75, 0.22, 0.17, 0.55)
"""... as a video's halo around that part."""
RELEASED_RGBA = (1.0, 0.55, 0.0, 0.9)
"""A structure weld just released by a removal (shown for `RELEASED_SHOW` s)."""
RELEASED_SHOW = 3.0

_ASSEMBLER_BY_CODE = {code: state for state, code in ASSEMBLER_CODES.items()}
_DELIVERER_BY_CODE = {code: state for state, code in DELIVERER_CODES.items()}


#: The state code a renderer gives a robot once it has failed (Sec. IV-A), and its colour.
FAILED_CODE = -2
FAILED_COLOUR = "#5a0f0f"


def state_colour(kind: str, code: int) -> str:
    """Hex colour of state ``code`` of an ``"assembler"`` or ``"deliverer"``."""
    if int(code) == FAILED_CODE:
        return FAILED_COLOUR
    if kind == "assembler":
        state = _ASSEMBLER_BY_CODE.get(int(code))
        return ASSEMBLER_STATE_COLOURS.get(state, UNKNOWN_STATE)  # type: ignore[arg-type]
    state = _DELIVERER_BY_CODE.get(int(code))
    return DELIVERER_STATE_COLOURS.get(state, UNKNOWN_STATE)  # type: ignore[arg-type]


def state_label(kind: str, code: int) -> str:
    if int(code) == FAILED_CODE:
        return "failed"
    table = _ASSEMBLER_BY_CODE if kind == "assembler" else _DELIVERER_BY_CODE
    state = table.get(int(code))
    return "?" if state is None else _LABELS.get(state.value, state.value.lower())


def rgba(colour: str, alpha: float = 1.0) -> tuple[float, float, float, float]:
    r, g, b, _ = to_rgba(colour)
    return (r, g, b, alpha)


def rgb255(colour: str) -> tuple[int, int, int]:
    r, g, b, _ = to_rgba(colour)
    return (round(255 * r), round(255 * g), round(255 * b))


def region_rgba(i: int, alpha: float = 1.0) -> tuple[float, float, float, float]:
    """Assembler i's region colour (the palette of the matplotlib figures)."""
    return rgba(robot_colour(i), alpha)


def legend_entries(kind: str, codes) -> list[tuple[str, str]]:
    """(label, colour) of each distinct state code that occurs, in code order."""
    return [(state_label(kind, c), state_colour(kind, c)) for c in sorted({int(c) for c in codes})]
