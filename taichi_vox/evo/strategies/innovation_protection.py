"""Morphological innovation protection (Cheney, Bongard, SunSpiral & Lipson 2018, J. R. Soc.
Interface 15: 20170937, "Scalable co-optimization of morphology and control in embodied machines").

The paper's idea (abstract): most morphological mutations first lower fitness because the
controller was tuned to the old body, so selection removes new bodies before their controllers
can re-adapt; innovation protection "temporarily reduces selection pressure on recently
morphologically changed individuals", giving "subsequent control policy mutations" time to
re-adapt. It does so inside age-fitness Pareto optimisation, by making age count the
generations since the lineage's last morphological change: an offspring whose body was mutated
starts at age 0, so on the (fitness up, age down) front it is dominated only by individuals that
are both fitter and at most as old, i.e. it competes with the young while its controller adapts.

What is taken here: exactly that age rule, on top of this package's AFPO (`strategies.afpo`:
the paper's P = 16, coin between body and controller mutation, one random immigrant, Pareto
selection). Not taken: the 2018 paper's robots, encodings, population sizes and budgets (ours
are Mertan & Cheney's). A controller-mutated offspring inherits its parent's age as in AFPO.
Only the source of the abstract text could be checked here (the search tool returned the
paper's abstract, not its methods section); the rule itself is the one this package's issue 21
states. With the same seeds, innovation protection draws the same random numbers as AFPO in the
same order (only ages, and hence selections, differ).
"""
from __future__ import annotations

from .afpo import AFPO, Params, State


class InnovationProtection(AFPO):
    name = "innovation-protection"
    State, Params = State, Params

    def offspring_age(self, parent_age: int, body_mutated: bool) -> int:
        """A new body resets the age to 0 (the protection); a controller mutation inherits it."""
        return 0 if body_mutated else int(parent_age)


__all__ = ["InnovationProtection", "Params", "State"]
