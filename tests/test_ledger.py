"""The part ledger's conservation check: every kind of inconsistency it exists to catch."""

import numpy as np
import pytest

from trussim.envs.ledger import CARRIED, DEPOT, HELD, PLACED, ConservationError, PartLedger
from trussim.models.truss import load_structure


@pytest.fixture()
def ledger() -> PartLedger:
    truss = load_structure("a-bridge")
    led = PartLedger(truss, truss.part_types)
    first = led.types[int(led.part_type[0])]
    led.dispense(first, 0)  # deliverer0 carries a part
    led.dispense(first, 1)
    led.hand_over(1, 0)  # assembler0 holds one
    slot = int(np.flatnonzero(led.slot_type == led.part_type[0])[0])
    led.place(0, slot)
    led.dispense(first, 1)
    led.hand_over(1, 2)
    led.check()
    return led


def broken(led: PartLedger, what: str) -> None:
    carried = int(np.flatnonzero(led.status == CARRIED)[0])
    held = int(np.flatnonzero(led.status == HELD)[0])
    depot = int(np.flatnonzero(led.status == DEPOT)[0])
    if what == "status":
        led.status[depot] = 9
    elif what == "placed":
        led.slot_placed[np.flatnonzero(~led.slot_placed)[0]] = True
    elif what == "carrier":
        led.holder[carried] = -1
    elif what == "two parts":
        led.status[held], led.holder[held] = CARRIED, led.holder[carried]
    elif what == "index":
        led.holder[held] = 5
    elif what == "stock":
        led.status[depot] = PLACED
        led.slot_placed[np.flatnonzero(~led.slot_placed)[0]] = True


@pytest.mark.parametrize("what, message", [
    ("status", "do not add up"), ("placed", "placed parts and filled slots disagree"),
    ("carrier", "has no carrier"), ("two parts", "a robot has two parts (carried)"),
    ("index", "held index disagrees"), ("stock", "depot stock count disagrees")])
def test_check_catches(ledger: PartLedger, what: str, message: str) -> None:
    broken(ledger, what)
    with pytest.raises(ConservationError, match=message.replace("(", r"\(").replace(")", r"\)")):
        ledger.check()
