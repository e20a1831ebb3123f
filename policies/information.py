"""Information laws: one-step maneuvers that climb an information measure other than OSA's.

Ours, not the paper's: they show why the paper weights information by cost. Each is EO plus a
maneuver at OSA's control-weight step (eq. 32: Delta_a = (Lambda(T1) / (2 beta)) grad f, with
the same measurement prediction, gating and camera rules as OSA), where f is the information
of the next measurement in another measure:

- ``aopt`` (A-optimal): f = lam_A tr(P^- - P^+), the drop in the trace of the covariance;
- ``dopt`` (D-optimal): f = lam_D log(det P^- / det P^+), the information gain in nats (its
  gradient is that of tr[W (P^- - P^+)] with W = (P^+)^-1 frozen at Delta = 0);
- ``perp``: no objective, the observer heuristic "accelerate perpendicular to the line of
  sight": Delta_a = ``PERP_GAIN`` a_max along the part of the relative velocity (V_v for a
  stationary point) perpendicular to the estimated line of sight (the direction that adds
  parallax), where OSA's maneuver applies.

OSA's f = tr[S_{k+1} H^T Gamma^-1 H] (eq. 30) with S_{k+1} = (s / Lambda) P E P (eq. 36),
that is f = (s / Lambda) tr[E (P^- - P^+)] (tr[S H^T Gamma^-1 H] = tr[W (P^- - P^+)] for
S = P W P), is the expected drop of the terminal cost; each law here hands the same gradient
kernel its own S = P W P. So that only the measure's shape differs, lam_A and lam_D scale
each measure to OSA's value at Delta = 0 (lam = f_OSA(0) / f(0)): the same expected value of
the next measurement, spread over the directions differently. The moving target (the 6-state
[X; V] filter): the measures are of the position block P^-_XX (the image informs V only
through X, H = [H_X, 0]; ``dopt``'s log-det ratio is that of the whole 6 x 6 covariance as
well, by the matrix determinant lemma: both equal log det(Gamma / R)), scaled to OSA's value
with its 6-state weight S_XX = [P^- W P^-]_XX (eq. 29); ``perp`` turns the relative velocity
V_v - V_hat_t across the line of sight (the rendezvous: V_v).
"""

from __future__ import annotations

from policies.problems import TerminalProblem
from policies.scripted import OSASuboptimalPolicy, ScriptedPolicy, register_policy
from vision_guidance_env.camera import measurement_rows
from vision_guidance_env.filters import ekf
from vision_guidance_env.linalg3 import mul3, sym3, sym3_inverse
from vision_guidance_env.ops import Ops, Real

PERP_GAIN = 0.1
"""The ``perp`` heuristic's maneuver, a fraction of a_max."""

_TINY = 1e-300


def _sandwich(p: tuple, w: tuple) -> tuple:
    """P W P of symmetric 3 x 3 matrices (6 entries, ``COV_INDEX``): the kernel's weight S
    for a cost drop tr[W (P^- - P^+)] (f = tr[S H^T Gamma^-1 H], eq. 30; S = P W P)."""
    P, W = sym3(p), sym3(w)
    PW = [[sum(P[i][k] * W[k][j] for k in range(3)) for j in range(3)] for i in range(3)]
    out = [[sum(PW[i][k] * P[k][j] for k in range(3)) for j in range(3)] for i in range(3)]
    return (out[0][0], out[1][1], out[2][2], out[0][1], out[0][2], out[1][2])


class _InformationPolicy(OSASuboptimalPolicy):
    """OSA's maneuver on another information measure (``information_weight``)."""

    def _values(
        self, pred: tuple, cov: tuple, att: tuple, coeff: Real, ops: Ops, s_osa: tuple | None
    ) -> tuple:
        """``(P^+, P^- - P^+, f_OSA)`` at Delta = 0: the update of P^- by a measurement at the
        predicted estimate (no innovation: only the covariance is used) and OSA's value
        f_OSA = tr[S H^T Gamma^-1 H] (eq. 30): with S = (s / Lambda) P E P (eq. 36) that is
        (s / Lambda) tr[E (P^- - P^+)]; with the 6-state filter's S = s_osa it is
        tr[P^-1 S P^-1 (P^- - P^+)] (P^- - P^+ = P H^T Gamma^-1 H P, P the position block:
        H = [H_X, 0] informs V only through it)."""
        _, h1, h2, *_ = measurement_rows(pred, att)
        _, updated = ekf.update_components(pred, cov, (h1, h2), att, self.mission.sigma)
        drop = tuple(c - u for c, u in zip(cov, updated, strict=True))
        if s_osa is None:
            m0, m1, m2 = self.mission.mask3
            return updated, drop, coeff * (m0 * drop[0] + m1 * drop[1] + m2 * drop[2])
        inv = sym3(sym3_inverse(cov, ops)[0])
        w = mul3(mul3(inv, sym3(s_osa)), inv)  # P^-1 S P^-1
        dm = sym3(drop)
        return updated, drop, sum(w[i][j] * dm[j][i] for i in range(3) for j in range(3))


class AOptimalPolicy(_InformationPolicy):
    """A-optimal: the maneuver climbing lam_A tr(P^- - P^+) (see the module docstring)."""

    name = "aopt"

    def information_weight(
        self, pred: tuple, cov: tuple, att: tuple, coeff: Real, ops: Ops,
        s_osa: tuple | None = None,
    ) -> tuple | None:  # fmt: skip
        _, drop, f_osa = self._values(pred, cov, att, coeff, ops, s_osa)
        f_a = drop[0] + drop[1] + drop[2]
        lam = f_osa / ops.maximum(f_a, _TINY)
        zero = 0.0 * lam
        return _sandwich(cov, (lam, lam, lam, zero, zero, zero))  # W = lam I


class DOptimalPolicy(_InformationPolicy):
    """D-optimal: the maneuver climbing lam_D log(det P^- / det P^+) (module docstring)."""

    name = "dopt"

    def information_weight(
        self, pred: tuple, cov: tuple, att: tuple, coeff: Real, ops: Ops,
        s_osa: tuple | None = None,
    ) -> tuple | None:  # fmt: skip
        updated, _, f_osa = self._values(pred, cov, att, coeff, ops, s_osa)
        inv_updated, det_updated = sym3_inverse(updated, ops)
        _, det_prior = sym3_inverse(cov, ops)
        f_d = ops.log(ops.maximum(det_prior / det_updated, 1.0 + 1e-15))  # [nats] > 0
        lam = f_osa / f_d
        return _sandwich(cov, tuple(lam * v for v in inv_updated))  # W = lam (P^+)^-1


class PerpendicularPolicy(ScriptedPolicy):
    """The observer heuristic: EO plus ``PERP_GAIN`` a_max along the part of the relative
    velocity (V_v for a stationary point) perpendicular to the estimated line of sight, where
    OSA's maneuver applies (the same gating: a point to inform and a measurement expected at
    t_{k+1}; module docstring)."""

    name = "perp"
    osa = True

    def _with_delta(self, p: TerminalProblem, a_eo: tuple, ops: Ops) -> tuple:
        if not ops.any(p.active):
            return a_eo
        expected = self._next_measurement(p, a_eo, ops)[3]  # OSA's gating
        x, y, z = p.estimate
        vx, vy, vz = p.velocity if p.closing_velocity is None else p.closing_velocity
        r2 = x * x + y * y + z * z
        along = (vx * x + vy * y + vz * z) / ops.maximum(r2, _TINY)
        px, py, pz = vx - along * x, vy - along * y, vz - along * z  # V_v across the LOS
        m0, m1, m2 = self.mission.mask3
        px, py, pz = px * m0, py * m1, pz * m2  # on the controlled axes
        norm = ops.sqrt(px * px + py * py + pz * pz)
        gain = PERP_GAIN * self.mission.a_max / ops.maximum(norm, _TINY)
        on = expected & (norm > 1e-9)
        where = ops.where
        return (
            a_eo[0] + where(on, gain * px, 0.0),
            a_eo[1] + where(on, gain * py, 0.0),
            a_eo[2] + where(on, gain * pz, 0.0),
        )


register_policy("aopt", AOptimalPolicy)
register_policy("dopt", DOptimalPolicy)
register_policy("perp", PerpendicularPolicy)

__all__ = ["PERP_GAIN", "AOptimalPolicy", "DOptimalPolicy", "PerpendicularPolicy"]
