"""The paper's guidance laws as policies with SB3's ``predict()`` protocol (and ours: the
information laws of ``policies.information``, the multi-step laws of ``policies.multistep``
and their amortised network, ``policies.amortised``)."""

from policies import (
    amortised,  # noqa: F401  (registers the amortised planner)
    information,  # noqa: F401  (registers the information laws)
    multistep,  # noqa: F401  (registers the multi-step laws)
)
from policies.scripted import (
    MARGIN_VARIANT,
    POLICIES,
    POLICY_NAMES,
    EstimatedOptimalPolicy,
    OSASuboptimalPolicy,
    ScriptedPolicy,
    make_policy,
    register_policy,
)

__all__ = [
    "MARGIN_VARIANT",
    "POLICIES",
    "POLICY_NAMES",
    "EstimatedOptimalPolicy",
    "OSASuboptimalPolicy",
    "ScriptedPolicy",
    "make_policy",
    "register_policy",
]
