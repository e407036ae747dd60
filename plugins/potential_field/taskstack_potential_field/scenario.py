"""The paper's §6.1 comparison, potential-field side (Figs. 8–9), registered by this plugin: the
motion of taskstack's ``paper_6_1_beyond_range`` with the potential field (additive, no priority)
in place of the joint-limit task."""

from __future__ import annotations

from taskstack.scenarios import ScenarioContext
from taskstack.scenarios.paper import paper_limits, paper_scenario, paper_stack, setup
from taskstack.stack import Stack
from taskstack_potential_field.task import DEFAULT_ETA, DEFAULT_INFLUENCE, PotentialFieldLimits


def potential_field(context: ScenarioContext) -> Stack:
    """The paper's 6.1 "beyond" motion, limits ±0.78 rad as there, the field's η (parameter
    ``eta``, default 0.5 rad⁴/s²) and ρ₀ (``influence``, default 0.08 rad): the paper's, this
    plugin's defaults."""
    lower, upper = paper_limits(
        setup("6.1 beyond", context.robot.name), context.model, context.robot.home_q
    )
    field = PotentialFieldLimits(
        lower=lower, upper=upper, influence=context.param("influence"), eta=context.param("eta")
    )
    return paper_stack(context, "6.1 beyond", limits=field, singular=False)


POTENTIAL_FIELD = paper_scenario(
    potential_field,
    "6.1 beyond",
    "paper 6.1 comparison: the same target with the potential field (η 0.5, ρ₀ 0.08)",
    parameters={"eta": DEFAULT_ETA, "influence": DEFAULT_INFLUENCE},
)
