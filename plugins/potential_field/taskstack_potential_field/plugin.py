"""The plugin module named by the ``potential_field`` entry point of the ``taskstack`` group."""

from __future__ import annotations

from taskstack.plugins import Registry, hookimpl
from taskstack_potential_field.task import PotentialFieldLimits


@hookimpl
def taskstack_register_tasks(registry: Registry) -> None:
    """Add ``potential_field_limits``."""
    registry.tasks.add(
        "potential_field_limits",
        PotentialFieldLimits,
        "potential-field joint-limit baseline (paper (44)–(45)), additive: no priority",
    )


@hookimpl
def taskstack_register_scenarios(registry: Registry) -> None:
    """Add ``paper_6_1_potential_field`` (the paper's Figs. 8–9)."""
    from taskstack_potential_field.scenario import POTENTIAL_FIELD

    registry.scenarios.add(
        "paper_6_1_potential_field",
        POTENTIAL_FIELD,
        "paper 6.1 comparison: the same target with the potential field (η 0.5, ρ₀ 0.08)",
    )
