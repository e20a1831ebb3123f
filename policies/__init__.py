"""The paper's guidance laws as policies with SB3's ``predict()`` protocol."""

from policies.scripted import (
    MARGIN_VARIANT,
    POLICIES,
    POLICY_NAMES,
    EstimatedOptimalPolicy,
    OSASuboptimalPolicy,
    ScriptedPolicy,
    make_policy,
)

__all__ = [
    "MARGIN_VARIANT",
    "POLICIES",
    "POLICY_NAMES",
    "EstimatedOptimalPolicy",
    "OSASuboptimalPolicy",
    "ScriptedPolicy",
    "make_policy",
]
