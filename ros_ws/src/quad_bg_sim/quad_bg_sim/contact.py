"""
Stance and swing of a leg from its own Link1 angle (MODEL.md §8).

A foot touches down at the anterior extreme position (Link1 stops swinging forward and starts
back) and lifts off at the posterior extreme (Link1 stops moving back and starts forward):
stance is retraction, swing is protraction. The hysteresis is in angle: a turning point counts
once Link1 has moved back from its extreme by more than ``hysteresis``, so a planted leg that the
load deflects for a moment stays planted and noise near a turning point cannot chatter. A leg
that does not move keeps its state.
"""

from dataclasses import dataclass
import math


@dataclass
class LegContact:
    """
    Contact state machine of one leg.

    :param hysteresis: angle [rad] Link1 must move back from an extreme before the leg switches.
    :param stance: the current state (True: the foot is on the ground).
    :param extreme: the extreme Link1 angle since the last switch: the smallest in stance
        (retraction), the largest in swing (protraction).
    """

    hysteresis: float
    stance: bool = True
    extreme: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.hysteresis) and self.hysteresis > 0.0):
            raise ValueError(f'contact hysteresis must be positive, got {self.hysteresis!r} rad')

    def reset(self, theta1: float, stance: bool = True) -> None:
        """Start in ``stance`` (default: standing) at Link1 angle ``theta1``."""
        self.stance = stance
        self.extreme = theta1

    def update(self, theta1: float) -> bool:
        """
        Take the leg's new Link1 angle; return True when the contact state switched.

        :param theta1: Link1 angle from the vertical [rad], positive forward.
        """
        if self.stance:
            if theta1 < self.extreme:
                self.extreme = theta1
            elif theta1 > self.extreme + self.hysteresis:   # past the posterior extreme
                self.stance, self.extreme = False, theta1
                return True
        else:
            if theta1 > self.extreme:
                self.extreme = theta1
            elif theta1 < self.extreme - self.hysteresis:   # past the anterior extreme
                self.stance, self.extreme = True, theta1
                return True
        return False
