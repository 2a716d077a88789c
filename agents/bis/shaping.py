"""Online Bayesian interaction shaping (section 3.3): pure numpy, no I/O, no clock.

``ShapingModel(templates, params)`` holds the learned regions and tactics with
the beliefs that change during a set: the keeper's expected responses per
tactic and the empirical reachability distribution RD. Per decision:

  1. ``current_region(z)`` (equation 4);
  2. ``sample(z, rng)``: Algorithm 1, tactic choice by equation 5 and iterated
     prediction of the keeper by equation 6;
  3. ``select(sequences)``: equations 7 to 12;
then, after a tactic has run, ``update_responses`` (equation 13) and
``update_reachability`` (equation 14).

The regions' Gaussians of equation 4 are ``agents.bis.region_gaussians``.
Joint states ``z`` given to this module are in region coordinates
(``regions.to_region_coords``). Regions are indexed 0..R-1 over every region of
the templates (the shaping regions and the final-state clusters); |ISR| in
equations 5 and 14 (written |TSR| in eq. 14) is R.

Choices where the paper is silent, all documented in docs/bis.md:
  - Eq. 5 gives unnormalised weights; a tactic is drawn with probability
    proportional to them over the region's tactics.
  - Eq. 6 applies ceil(dt / n_bar) sampled responses, each a change per n_bar;
    with ``partial_segments`` the last one is scaled by the fraction of n_bar
    that the tactic's last segment lasts, so a 0.3 s tactic moves the keeper by
    0.3 s worth of response, not a full second's.
  - Algorithm 1 reuses j for its inner loop (a typo); the sequence length and
    the response count are separate counters here.
  - A region with no tactics ends a sequence early (it cannot be extended).
  - Eq. 13 with ``merge_short``: a segment shorter than the tactic's
    demonstrated last segment (the agent ends a moving tactic once its target
    pose is reached) is merged with the tactic's next segment(s) until the
    span is as long, so a response is measured over as long a span as the
    learned ones instead of a 0.1 s change scaled up tenfold.
  - Target regions are one-sided in the keeper's lateral offset y' (issue 13):
    eq. 4 counts a keeper at least as far out as a target region's keepers as
    at its mean, and ``locate`` is the one test of "in a target region" for
    Algorithm 1, eq. 14 and the agent's kick rule (equation 15's theta * y' < 0
    holds for every keeper further out).
  - Eq. 14 can push a probability below 0: it is clipped at 0 before the
    normalisation the paper asks for.
  - If the normalisation term of eq. 11 is 0 (every likelihood is 0), the
    posterior is the prior.
  - No sequence reaching a target (section 3.3.2): pick the sequence whose
    last expected region is the fewest tactic-graph hops from a target region
    (the tactic graph of figure 6(c): edges from a tactic's region to the
    region of its target state), ties broken by the eq. 12 posterior.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from itertools import chain
from typing import NamedTuple

import numpy as np
from scipy.special import ndtr

from agents.bis.region_gaussians import RegionGaussians
from agents.bis.regions import to_region_coords
from agents.bis.sampling import PassSampler
from agents.bis.shot import ShotModel, ShotParams, ShotTerms
from agents.bis.tactics import keeper_change, segment_count
from agents.bis.templates import Templates


@dataclass(frozen=True, slots=True)
class ShapingParams:
    n_s: int = 20  # N_S: sequences sampled per decision
    l_s: int = 10  # L_S: longest sequence
    beta: float = 0.1  # penalty for sequences that do not end in a target region
    gamma: float = 0.7  # discount of later tactics in the likelihood
    w: float = 0.1  # reachability update weight
    u: int = 1  # tactics between two sequence selections
    n_bar: float = 1.0  # response interval, s
    partial_segments: bool = True
    # Eq. 13: a segment shorter than the tactic's demonstrated last segment is
    # held and merged with the next segment(s) of the same tactic until the
    # merged span is as long, instead of being scaled up on its own.
    merge_short: bool = True
    learn: bool = True  # belief updates on (False: the "no-update" ablation)
    # The keeper part of a target region, one-sided (``ShapingModel.keeper_part``):
    # y' on the region's side and at most ``keeper_sd`` standard deviations nearer
    # the centre than its mean. ``one_sided`` applies the same test to eq. 4 and
    # Algorithm 1 (False: their full Gaussian in y', as before issue 13).
    keeper_sd: float = 0.0
    one_sided: bool = True
    # m of eq. 13 at least this (0: the template's m = ceil(c dt / n_bar)).
    min_bound: int = 0
    # Eq. 6 predicts over the tactic's template dt ("template") or over the mean
    # duration it has run for in this set ("executed", learned like eq. 13).
    eq6_duration: str = "template"
    # The open-shot case of the target test (issue 21, ``agents/bis/shot.py``).
    shot: ShotParams = field(default_factory=ShotParams)
    # Eq. 13's responses against the templates' (``ShapingModel.mobility``): the
    # templates' keeper counts as this many of its mean responses.
    mobility_prior: float = 3.0
    # The keeper's dive: the templates' keeper counts as this many dives at a shot.
    dive_prior: float = 2.0
    # Issue 21, learning against an adaptive keeper (docs/report/bis-log.md):
    # a save counts as a dive (the keeper reached the shot; not diving at a shot
    # it blocked standing is no evidence that it would not dive), and
    # ``forget``: after each trial the learned keeper statistics of mobility,
    # reaction and dive (not their priors) are multiplied by this (1: no forgetting).
    save_is_dive: bool = False
    forget: float = 1.0
    # After each trial eqs. 13 and 14 back to the templates (learning within a trial only).
    reset_trial: bool = False

    def __post_init__(self) -> None:
        if self.n_s < 1 or self.l_s < 1 or self.u < 1:
            raise ValueError("n_s, l_s and u must be >= 1")
        if self.min_bound < 0 or self.keeper_sd < 0:
            raise ValueError("min_bound and keeper_sd must be >= 0")
        if self.mobility_prior <= 0 or self.dive_prior <= 0:
            raise ValueError("mobility_prior and dive_prior must be > 0")
        if not 0.0 < self.forget <= 1.0:
            raise ValueError(f"forget must be in (0, 1], got {self.forget}")
        if self.eq6_duration not in ("template", "executed"):
            raise ValueError("eq6_duration must be 'template' or 'executed'")
        if not (0.0 < self.beta <= 1.0 and 0.0 < self.gamma <= 1.0 and 0.0 < self.w < 1.0):
            raise ValueError("need 0 < beta <= 1, 0 < gamma <= 1, 0 < w < 1")
        if self.n_bar <= 0:
            raise ValueError("n_bar must be > 0")


class Step(NamedTuple):
    """A tactic of a sampled sequence, from ``prev`` (rho_-1), expected to reach ``nxt``.

    A NamedTuple, not a dataclass: Algorithm 1 makes up to N_S * L_S of them per
    decision, and a tuple is several times cheaper to build.
    """

    tactic: int
    prev: int
    nxt: int


@dataclass(frozen=True, slots=True)
class Choice:
    sequence: tuple[Step, ...]
    posterior: float
    reaches_target: bool
    fallback: bool  # chosen by the section 3.3.2 fallback, no sequence reached a target
    posteriors: tuple[float, ...] = ()


@dataclass(slots=True)
class Responses:
    """tau.{r} with its bound m: the oldest is replaced once m are held (equation 13)."""

    items: deque[np.ndarray]
    bound: int
    cache: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

    def add(self, m: np.ndarray) -> None:
        self.items.append(np.asarray(m, dtype=float).reshape(3))  # deque(maxlen=m) drops the oldest
        self.cache = np.array(self.items).reshape(-1, 3)


class ShapingModel:
    def __init__(self, templates: Templates, params: ShapingParams | None = None) -> None:
        self.params = params or ShapingParams()
        self.templates = templates
        regions = templates.regions
        self.n_regions = len(regions)
        self.is_target = np.array([r.target for r in regions], dtype=bool)
        means = np.array([r.mean for r in regions])
        covs = np.array([r.cov for r in regions])
        floor = np.abs(means[:, 4]) - self.params.keeper_sd * np.sqrt(covs[:, 4, 4])
        self.gauss = RegionGaussians(
            means, covs, self.is_target if self.params.one_sided else None, floor
        )
        self.region_tactics = [np.array(r.tactics, dtype=np.int64) for r in regions]
        tactics = templates.tactics
        self.dt = np.array([t.dt for t in tactics])
        self._dt_list: list[float] = self.dt.tolist()
        self._is_target_list: list[bool] = self.is_target.tolist()
        # The striker part of each tactic's target state, in region coordinates.
        self.target_z = to_region_coords(np.array([t.target_state for t in tactics]))
        self.region_of_tactic = np.full(len(tactics), -1, dtype=np.int64)
        for r, ts in enumerate(self.region_tactics):
            self.region_of_tactic[ts] = r
        bounds = [max(t.bound, self.params.min_bound) for t in tactics]
        self.responses = [
            Responses(deque((row.copy() for row in t.responses), maxlen=b), b)
            for t, b in zip(tactics, bounds, strict=True)
        ]
        for resp in self.responses:
            resp.cache = np.array(resp.items).reshape(-1, 3)
        n_bar = self.params.n_bar
        self.segments = np.array([segment_count(t.dt, n_bar) for t in tactics], dtype=np.int64)
        last = self.dt - (self.segments - 1) * n_bar
        self.last_weight = np.clip(last / n_bar, 0.0, 1.0) if self.params.partial_segments else None
        # RD (equation 3), sparse: only entries that have left perfect control are stored.
        self.rd: dict[tuple[int, int, int], np.ndarray] = {}
        # Per (rho_1, tau): sum over rho-hat of P(rho-hat | rho_1, tau, rho-hat), for eq. 5.
        self._diag: dict[tuple[int, int], float] = {}
        # Eq. 13 with merge_short: the demonstrated last-segment length per tactic
        # and the keeper change and span held so far (a pending merged segment).
        self.min_span = self.dt - (self.segments - 1) * n_bar
        self._pending: dict[int, tuple[np.ndarray, float]] = {}
        # Eq. 6 with eq6_duration = "executed": the mean run duration per tactic,
        # the template's dt counted as the first of ``_runs`` runs.
        self.exec_dt = self.dt.copy()
        self._runs = np.ones(len(tactics))
        # The open-shot case of the target test: its keeper-free terms per tactic
        # target pose (Algorithm 1's predicted striker part) and the belief of how
        # far the keeper moves (eq. 13's responses against the templates').
        self.shot = ShotModel(self.params.shot)
        self._open = self.params.shot.open_shot
        self._tactic_shot: ShotTerms = self.shot.terms(self.target_z[:, :3])
        self._shot_tactics = self._tactic_shot.lined.copy()
        # The same terms as one (tactics, 8) array: one fancy index per pass of Algorithm 1.
        self._walk_gain = math.nan
        self._walk_cache = np.zeros(len(tactics))
        self._tactic_shot_cols = np.column_stack([np.asarray(a, float) for a in self._tactic_shot])
        # The templates' mean lateral response of each tactic (m per n_bar, signed).
        self._template_lateral = np.array(
            [float(np.asarray(t.responses)[:, 1].mean()) if len(t.responses) else 0.0
             for t in tactics]
        )  # fmt: skip
        counted = self._template_lateral[self._template_lateral != 0.0]
        prior = self.params.mobility_prior * (
            float(np.square(counted).mean()) if len(counted) else 1.0
        )
        self._follow_xy = prior  # sum of expected x observed lateral change, with the prior's
        self._follow_xx = prior  # sum of expected^2, with the prior's
        self._follow_prior = prior
        self.mobility = 1.0
        # Whether the keeper dives at a shot in its reach: the templates' keeper
        # (HAG) did, counted as ``dive_prior`` dives; learned per kick (update_dive).
        self._dives = self._dive_trials = self.params.dive_prior
        self.dive_belief = 1.0
        # How far the keeper moved towards the shot between the kick and the ball's
        # arrival, as a gain on the full walk (update_reaction); prior: dive_prior shots at 1.
        self._reaction_sum = self._reaction_n = self.params.dive_prior
        self.reaction = 1.0
        self._powers: list[float] = []  # gamma^i for eq. 10, as many as the longest sequence
        self._pass_gain = math.nan
        self._pass_shot = np.zeros((len(tactics), 5))
        # Eq. 4's striker share of each tactic's target pose (``RegionGaussians.split``).
        self._tactic_sq = self.gauss.striker_sq(self._target_striker_wrapped())
        self._build_caches()
        self.hops = self._hops_to_target()
        self._sampler = PassSampler(self, Step)

    # --- equation 3 -----------------------------------------------------------------

    def reach(self, rho1: int, tau: int, rho2: int) -> np.ndarray:
        """P(. | rho1, tau, rho2) over all regions (perfect control until updated)."""
        p = self.rd.get((rho1, tau, rho2))
        if p is None:
            p = np.zeros(self.n_regions)
            p[rho2] = 1.0
        return p

    def reach_prob(self, rho3: int, rho1: int, tau: int, rho2: int) -> float:
        p = self.rd.get((rho1, tau, rho2))
        if p is None:
            return 1.0 if rho3 == rho2 else 0.0
        return float(p[rho3])

    # --- equation 4 -----------------------------------------------------------------

    def current_region(self, z: np.ndarray) -> int:
        return int(self.gauss.argmax(z))

    def nearest_shaping_region(self, z: np.ndarray) -> int:
        """Equation 4 restricted to regions that hold tactics (the paper's ISR)."""
        return int(self._nearest_shaping(np.asarray(z, dtype=float)))

    def _nearest_shaping(self, z: np.ndarray) -> np.ndarray:
        lp = self.gauss.log_pdf(z)
        return np.argmax(np.where(self._n_tactics > 0, lp, -np.inf), axis=-1)

    # --- the target-region test: one definition for eq. 4, Algorithm 1, the kick ------

    def keeper_part(self, z: np.ndarray, r: int) -> bool:
        """The keeper part of target region r: y' on its side, at least its floor out.

        The floor is the region's mean |y'| less ``keeper_sd`` standard
        deviations: where the demonstrators' keepers were when they scored.
        Equation 15's theta * y' < 0 is one-sided too: a keeper further out is
        at least as good for the striker.
        """
        g = self.gauss
        return bool(g.side[r] * float(np.asarray(z)[4]) >= g.floor_eps[r])

    def locate(self, z: np.ndarray, v_keeper: float = 0.0) -> tuple[int, bool]:
        """The region of joint state ``z`` and whether ``z`` is in a target region.

        In a target region means either case of the one target test:
        - *demonstrated* (equation 15): eq. 4 (one-sided in y' for target
          regions) picks a target region and its keeper part holds;
        - *open shot* (issue 21, ``agents/bis/shot.py``): the striker is lined
          up and its shot scores against the keeper as believed (estimate,
          its sd, its lateral velocity ``v_keeper`` in m/s, ``mobility``) with
          probability at least ``ShotParams.p_goal``; the region is then the
          target region eq. 4 ranks first.
        With ``one_sided``, a state that eq. 4 puts in a target region whose
        keeper part fails, and that is no open shot, is in the nearest shaping
        region instead, in Algorithm 1 and for eq. 14 alike.
        """
        z = np.asarray(z, dtype=float)
        lp = self.gauss.log_pdf(z)
        r = int(np.argmax(lp))
        if self.is_target[r] and self.keeper_part(z, r):
            return r, True
        if self.open_shot(z, v_keeper):
            return int(np.argmax(lp + self._target_only)), True
        if not self.is_target[r] or not self.params.one_sided:
            return r, False
        return int(np.argmax(np.where(self._n_tactics > 0, lp, -np.inf))), False

    def shot_chance(self, z: np.ndarray, v_keeper: float = 0.0) -> float:
        """The open-shot case's probability of a goal for one state (0 when not lined up)."""
        z = np.asarray(z, dtype=float)
        if not self.shot.is_lined(z[:3]):
            return 0.0  # p_goal's answer for a striker not lined up, without the rest
        return float(self.shot.p_goal(z, v_keeper, self.reach_gain, self.dive_belief)[0])

    @property
    def reach_gain(self) -> float:
        """The keeper's believed mobility for the shot: the larger of how far it follows
        a feint (``mobility``, eq. 13) and how far it moved during past shots (``reaction``)."""
        return max(self.mobility, self.reaction)

    def best_shot(self, z: np.ndarray, v_keeper: float = 0.0, around: float | None = None) -> float:
        """The heading of the likeliest shot (near ``around`` if given), for the kick."""
        return self.shot.best_aim(z, v_keeper, self.reach_gain, self.dive_belief, around)[0]

    def open_shot(self, z: np.ndarray, v_keeper: float = 0.0) -> bool:
        """The open-shot case of the target test for one state."""
        return self._open and self.shot_chance(z, v_keeper) >= self.params.shot.p_goal

    def _walk_of(self, taus: np.ndarray) -> np.ndarray:
        """The keeper's walk from rest in each tactic's shot time, at the current reach_gain."""
        gain = self.reach_gain
        if gain != self._walk_gain:
            self._walk_gain = gain
            self._walk_cache = self.shot.walk(np.zeros(len(self.dt)), self._tactic_shot.t, gain)
        return self._walk_cache[taus]

    def _locate_many(self, states: np.ndarray, tau: np.ndarray | None = None) -> np.ndarray:
        """``locate`` over rows of ``states``: the regions (target only if in it).

        ``tau``: the tactics whose target poses are the rows' striker parts
        (Algorithm 1), so the shot terms are read, not computed. The keepers
        are taken at rest (lateral velocity 0).
        """
        lp = self.gauss.log_pdf(states)
        nxt = lp.argmax(axis=-1)
        if self.params.one_sided:
            g = self.gauss
            bad = self.is_target[nxt] & (g.side[nxt] * states[:, 4] < g.floor_eps[nxt])
            if bad.any():
                nxt[bad] = (lp[bad] + self._no_tactics_penalty).argmax(axis=-1)
        if self._open:
            miss = ~self.is_target[nxt]
            if tau is not None:
                miss &= self._shot_tactics[tau]
            rows = np.flatnonzero(miss)
            if len(rows):
                y = states[rows, 4]
                if tau is None:
                    terms = self.shot.terms(states[rows, :3])
                    p = self.shot.p_given(terms, y, 0.0, self.reach_gain, self.dive_belief)
                else:
                    # Algorithm 1: the keeper predicted at rest after the tactic (eq. 6
                    # has moved it), so its walk depends on the tactic only (cached).
                    t_rows = tau[rows]
                    terms = ShotTerms(*self._tactic_shot_cols[t_rows].T)
                    w = self._walk_of(t_rows)
                    p = self.shot.p_between(terms, y + w, y - w, self.dive_belief)
                hit = rows[p >= self.params.shot.p_goal]
                if len(hit):
                    nxt[hit] = (lp[hit] + self._target_only).argmax(axis=-1)
        return nxt

    # --- equation 5 -----------------------------------------------------------------

    def tactic_weights(self, rho: int) -> np.ndarray:
        """(1/|ISR|) sum over rho-hat of P(rho-hat | rho, tau, rho-hat), per tactic of rho."""
        ts = self.region_tactics[rho]
        n = float(self.n_regions)
        return np.array([self._diag.get((rho, int(t)), n) / n for t in ts])

    def tactic_probabilities(self, rho: int) -> np.ndarray:
        w = self.tactic_weights(rho)
        total = w.sum()
        return w / total if total > 0 else np.full(len(w), 1.0 / max(len(w), 1))

    # --- Algorithm 1 with equation 6 -----------------------------------------------

    def predict_keeper(self, keeper: np.ndarray, tau: int, picks: np.ndarray) -> np.ndarray:
        """Equation 6: apply ceil(dt/n_bar) responses of ``tau`` (indices ``picks``) to s'."""
        resp = self.responses[tau].cache[picks]
        if self.last_weight is not None:
            resp = resp.copy()
            resp[-1] *= self.last_weight[tau]
        return keeper + resp.sum(axis=0)

    def sample(
        self, z: np.ndarray, rng: np.random.Generator, start: int | None = None
    ) -> list[tuple[Step, ...]]:
        """Algorithm 1 from joint state ``z``: N_S sequences of at most L_S tactics.

        The N_S sequences are independent; they are advanced in lockstep, one
        tactic each per pass, so that equation 4 runs once per pass for all of
        them (vectorised) instead of once per predicted tactic. ``start``
        overrides the current region (the agent passes the nearest shaping
        region when it stands in a target region it may not kick from yet).

        The passes run in ``agents.bis.sampling.PassSampler`` when it supports
        the model (the same sequences, bit for bit, in fewer numpy calls: issue
        21's latency); ``sample_plain`` is the general code it stands in for.
        """
        if self._sampler.supports:
            first = self.locate(z)[0] if start is None else start
            return self._sampler.sample(z, rng, first)
        return self.sample_plain(z, rng, start)

    def sample_plain(
        self, z: np.ndarray, rng: np.random.Generator, start: int | None = None
    ) -> list[tuple[Step, ...]]:
        """``sample`` by the general code (any model; tests/bis/test_fast_paths.py)."""
        p = self.params
        n = p.n_s
        u_tactic = rng.random((p.l_s, n))
        u_resp = rng.random((p.l_s, n, self._max_segments))
        first = self.locate(z)[0] if start is None else start
        rho = np.full(n, first, dtype=np.int64)
        # Only the keeper part of a predicted state carries over to the next pass:
        # the striker part is the chosen tactic's target (``_target_striker``).
        keeper = np.empty((n, 3))
        keeper[:] = np.asarray(z, dtype=float)[3:]
        # Every row advances in every pass (a finished row's results are dropped:
        # the rows are independent, and a fixed batch costs fewer calls than
        # compacting it); ``active``: the sequences still being extended.
        if not self._extendable[first]:
            return [() for _ in range(n)]
        active = np.ones(n, dtype=bool)
        passes = []
        for j in range(p.l_s):
            # Equation 5: inverse-CDF draw over each region's tactics (the last
            # cumulative weight is above 1 and the padding 2, so k < |tactics|).
            k = np.add.reduce(self._tactic_cdf[rho] < u_tactic[j][:, None], axis=1)
            tau = self._tactic_ids[rho, k]
            # Equation 6: ceil(dt / n_bar) responses drawn from tau.{r}, summed (weighted).
            counts = self._resp_count[tau][:, None]
            picks = (u_resp[j] * counts).astype(np.int64)
            if not self._all_responded:
                # (u < 1 times a whole c >= 1 rounds below c, so this is needed only
                # for a tactic with no response, c = 0.)
                picks = np.minimum(picks, counts - 1)
            resp = self._resp_pad[tau[:, None], picks]
            keeper = keeper + (self._seg_weight[tau][:, None, :] @ resp)[:, 0, :]
            keeper[:, 2] = np.remainder(keeper[:, 2] + math.pi, 2.0 * math.pi) - math.pi
            nxt = self._locate_pass(
                np.concatenate((self._target_striker[tau], keeper), axis=1), tau
            )
            passes.append((active, tau, rho, nxt))
            rho = nxt
            active = active & self._extendable[nxt]
            if not np.count_nonzero(active):
                break
        seqs: list[list[Step]] = [[] for _ in range(n)]
        make = tuple.__new__  # Step(t, a, b) without the Python-level __new__
        for on, taus, prevs, nxts in passes:
            t_l, a_l, b_l = taus.tolist(), prevs.tolist(), nxts.tolist()
            for i in on.nonzero()[0].tolist():
                seqs[i].append(make(Step, (t_l[i], a_l[i], b_l[i])))
        return [tuple(q) for q in seqs]

    def _locate_pass(self, states: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """``_locate_many(states, tau)`` for one pass of Algorithm 1, the same numbers.

        The striker parts are the tactics' target poses, so their share of eq. 4
        (``_tactic_sq``) and of the shot test (``_pass_shot``) is read, not computed.
        """
        g = self.gauss
        if g.split and len(tau) >= 2:
            lp = g.log_pdf_given(states, self._tactic_sq[tau])
        else:
            lp = g.log_pdf(states)
        nxt = lp.argmax(axis=-1)
        tn = self.is_target[nxt]
        if self.params.one_sided and np.count_nonzero(tn):
            bad = tn & (g.side[nxt] * states[:, 4] < g.floor_eps[nxt])
            if np.count_nonzero(bad):
                nxt[bad] = (lp[bad] + self._no_tactics_penalty).argmax(axis=-1)
                tn = self.is_target[nxt]
        if not self._open:
            return nxt
        # The keeper predicted at rest after the tactic (eq. 6 has moved it), so its
        # walk depends on the tactic only: ``ShotModel.p_between`` with hi, lo = y +- walk,
        # for every row (cheaper in calls than picking the rows first; a row that is
        # not lined up, or already in a target region, is dropped after).
        c = self._pass_shot_terms()[tau]
        y = states[:, 4]
        w = c[:, 4]
        hi = y + w
        lo = y - w
        shot = self.shot
        dive = self.dive_belief
        e = np.empty((4 if dive < 1.0 else 2, len(tau)))
        np.add(hi, shot.reach, out=e[0])
        np.subtract(lo, shot.reach, out=e[1])
        if dive < 1.0:
            body = shot.reach - shot.dive_reach
            np.add(hi, body, out=e[2])
            np.subtract(lo, body, out=e[3])
        e -= c[:, 0]
        e /= c[:, 1]
        phi = ndtr(e)
        p = np.maximum(c[:, 2] - phi[0], 0.0) + np.maximum(phi[1] - c[:, 3], 0.0)
        if dive < 1.0:
            p_body = np.maximum(c[:, 2] - phi[2], 0.0) + np.maximum(phi[3] - c[:, 3], 0.0)
            p = dive * p + (1.0 - dive) * p_body
        open_ = p >= self.params.shot.p_goal
        open_ &= self._shot_tactics[tau]
        open_ &= ~tn
        hit = open_.nonzero()[0]
        if len(hit):
            nxt[hit] = (lp[hit] + self._target_only).argmax(axis=-1)
        return nxt

    def _pass_shot_terms(self) -> np.ndarray:
        """(tactics, 5): y_s, sd_e, top, bottom of each target pose's shot and the walk."""
        gain = self.reach_gain
        if gain != self._pass_gain:
            self._pass_gain = gain
            t = self._tactic_shot
            walk = self.shot.walk(np.zeros(len(self.dt)), t.t, gain)
            self._pass_shot = np.column_stack([t.y_s, t.sd_e, t.top, t.bottom, walk])
        return self._pass_shot

    def _build_caches(self) -> None:
        """Padded arrays behind the vectorised sampler (rebuilt rows on every update)."""
        n_t = np.array([len(t) for t in self.region_tactics], dtype=np.int64)
        width = max(1, int(n_t.max()))
        self._n_tactics = n_t
        # Algorithm 1 extends a sequence from a region that is no target and has tactics.
        self._extendable = ~self.is_target & (n_t > 0)
        # A tactic's target striker pose in region coordinates, heading wrapped to
        # [-pi, pi) as Algorithm 1 wraps a predicted state.
        self._target_striker = self._target_striker_wrapped()
        self._no_tactics_penalty = np.where(n_t > 0, 0.0, -np.inf)
        self._target_only = np.where(self.is_target, 0.0, -np.inf)
        self._tactic_ids = np.zeros((self.n_regions, width), dtype=np.int64)
        self._tactic_cdf = np.full((self.n_regions, width), 2.0)
        for r, ts in enumerate(self.region_tactics):
            self._tactic_ids[r, : len(ts)] = ts
            self._refresh_cdf(r)
        bound_max = max(r.bound for r in self.responses)
        self._max_segments = int(self.segments.max())
        # Equation 6's weights per tactic: 1 per full segment, the last one's fraction.
        seg_index = np.arange(self._max_segments)
        self._seg_weight = (seg_index[None, :] < self.segments[:, None]).astype(float)
        if self.last_weight is not None:
            rows = np.arange(len(self.segments))
            self._seg_weight[rows, self.segments - 1] = self.last_weight
        self._resp_pad = np.zeros((len(self.responses), max(bound_max, 1), 3))
        self._resp_count = np.zeros(len(self.responses), dtype=np.int64)
        for t in range(len(self.responses)):
            self._refresh_responses(t)
        # Every tactic holds a response (eq. 13 only ever adds one, so this stays true).
        self._all_responded = bool(self._resp_count.min(initial=1) >= 1)

    def _target_striker_wrapped(self) -> np.ndarray:
        """The tactics' target striker poses, heading wrapped to [-pi, pi)."""
        out = self.target_z[:, :3].copy()
        out[:, 2] = np.remainder(out[:, 2] + math.pi, 2.0 * math.pi) - math.pi
        return out

    def _refresh_cdf(self, r: int) -> None:
        n = len(self.region_tactics[r])
        if n:
            self._tactic_cdf[r, :n] = np.cumsum(self.tactic_probabilities(r))
            self._tactic_cdf[r, n - 1] = 1.0 + 1e-12  # a draw in [0, 1) always lands

    def _refresh_duration(self, t: int) -> None:
        """Eq. 6's segment weights of tactic t over its executed mean duration."""
        n_bar = self.params.n_bar
        d = float(self.exec_dt[t])
        full = min(int(d // n_bar), self._max_segments)
        row = np.zeros(self._max_segments)
        row[:full] = 1.0
        if full < self._max_segments:
            row[full] = (d - full * n_bar) / n_bar if self.params.partial_segments else 1.0
        self._seg_weight[t] = row

    def _refresh_responses(self, t: int) -> None:
        c = self.responses[t].cache
        self._resp_pad[t, : len(c)] = c
        self._resp_count[t] = len(c)

    # --- equations 7 to 12 -----------------------------------------------------------

    def beta_of(self, seq: tuple[Step, ...]) -> float:
        return 1.0 if seq and self.is_target[seq[-1].nxt] else self.params.beta

    def prior(self, seqs: list[tuple[Step, ...]]) -> np.ndarray:
        """Equation 8: beta(tau s) * T^-1(tau s) / sum over the samples of T^-1."""
        dt = self._dt_list
        inv_t = np.array([1.0 / sum(dt[s.tactic] for s in q) if q else 0.0 for q in seqs])
        total = inv_t.sum()
        betas = np.array([self.beta_of(q) for q in seqs])
        return betas * (inv_t / total if total > 0 else inv_t)

    def likelihood(self, seq: tuple[Step, ...]) -> float:
        """Equations 9 and 10: beta/|tau s| * sum gamma^(i-1) P(rho_+1 | rho_-1, tau_i, rho_+1)."""
        if not seq:
            return 0.0
        g = self.params.gamma
        total = sum(
            g**i * self.reach_prob(s.nxt, s.prev, s.tactic, s.nxt) for i, s in enumerate(seq)
        )
        return self.beta_of(seq) / len(seq) * total

    def _likelihoods(self, seqs: list[tuple[Step, ...]]) -> list[float]:
        """``likelihood`` of each sequence: the same arithmetic in the same order, inlined."""
        g = self.params.gamma
        beta = self.params.beta
        rd = self.rd
        target = self._is_target_list
        powers = [g**i for i in range(max((len(q) for q in seqs), default=0))]
        out = []
        for q in seqs:
            if not q:
                out.append(0.0)
                continue
            total = 0.0
            for gi, s in zip(powers, q, strict=False):  # powers: as many as the longest
                p = rd.get((s.prev, s.tactic, s.nxt))
                total += gi * (1.0 if p is None else float(p[s.nxt]))
            out.append((1.0 if target[q[-1].nxt] else beta) / len(q) * total)
        return out

    def posterior(self, seqs: list[tuple[Step, ...]]) -> np.ndarray:
        """Equations 7 and 11: likelihood * prior / normalisation."""
        prior = self.prior(seqs)
        joint = np.array(self._likelihoods(seqs)) * prior
        z = joint.sum()
        if z > 0:
            return joint / z
        ps = prior.sum()
        return prior / ps if ps > 0 else np.full(len(seqs), 1.0 / max(len(seqs), 1))

    def _posterior_fast(self, cands: list[tuple[Step, ...]]) -> tuple[np.ndarray, bool]:
        """``posterior`` of non-empty sequences, and whether any of them reaches a target.

        The same arithmetic in the same order, on arrays padded with zeros: the
        sums of eqs. 8 and 10 are running sums (``cumsum`` adds left to right, as
        Python's ``sum`` does, and adding the padding's 0.0 changes nothing).
        """
        lens = np.array([len(q) for q in cands])
        flat = [s for q in cands for s in q]
        # tactic, prev, nxt (from a flat iterator: far cheaper than from the tuples)
        steps = np.fromiter(chain.from_iterable(flat), np.int64, 3 * len(flat)).reshape(-1, 3)
        m, width = len(cands), int(lens.max())
        ends = np.cumsum(lens)
        row = np.repeat(np.arange(m), lens)
        col = np.arange(len(flat)) - np.repeat(ends - lens, lens)
        pad = np.zeros((m, width))
        pad[row, col] = self.dt[steps[:, 0]]
        inv = 1.0 / np.cumsum(pad, axis=1)[:, -1]
        hit = self.is_target[steps[ends - 1, 2]]
        betas = np.where(hit, 1.0, self.params.beta)
        if len(self._powers) < width:
            g = self.params.gamma
            self._powers = [g**i for i in range(width)]
        gi = np.array(self._powers[:width])[col]
        rd = self.rd
        if rd:  # P(rho_+1 | rho_-1, tau, rho_+1): perfect control until updated
            reach = [1.0 if (p := rd.get((a, t, c))) is None else float(p[c]) for t, a, c in flat]
            gi = gi * np.array(reach)
        pad[row, col] = gi
        lik = betas / lens * np.cumsum(pad, axis=1)[:, -1]
        tot = inv.sum()
        prior = betas * (inv / tot if tot > 0 else inv)
        joint = lik * prior
        z = joint.sum()
        if z > 0:
            return joint / z, bool(hit.any())
        ps = prior.sum()
        post = prior / ps if ps > 0 else np.full(m, 1.0 / m)
        return post, bool(hit.any())

    def select(self, seqs: list[tuple[Step, ...]]) -> Choice | None:
        """Equation 12 (argmax posterior), or the section 3.3.2 fallback; None if nothing to do."""
        cands = [q for q in seqs if q]
        if not cands:
            return None
        post, reaching = self._posterior_fast(cands)
        if reaching:
            best = int(np.argmax(post))
            fallback = False
        else:
            hops = np.array([self.hops[q[-1].nxt] for q in cands], dtype=float)
            best = int(np.lexsort((-post, hops))[0])
            fallback = True
        return Choice(
            cands[best],
            float(post[best]),
            self.is_target[cands[best][-1].nxt],
            fallback,
            tuple(post.tolist()),
        )

    # --- belief updates: equations 13 and 14 ----------------------------------------

    def update_responses(
        self, tau: int, keeper_poses: list[np.ndarray], times: list[float]
    ) -> None:
        """Equation 13 for each n_bar segment: s'_{t2} - s'_{t1}, per n_bar for a short last one."""
        if not self.params.learn:
            return
        n_bar = self.params.n_bar
        for (a, ta), (b, tb) in zip(
            zip(keeper_poses[:-1], times[:-1], strict=True),
            zip(keeper_poses[1:], times[1:], strict=True),
            strict=True,
        ):
            span = tb - ta
            if span <= 1e-6:
                continue
            change = keeper_change(a, b)
            if self.params.merge_short:
                held, held_span = self._pending.pop(tau, (np.zeros(3), 0.0))
                change, span = held + change, held_span + span
                if span < self.min_span[tau] - 1e-9:
                    self._pending[tau] = (change, span)
                    continue
            self.responses[tau].add(change * (n_bar / span))
            self._learn_mobility(tau, float(change[1]), span)
        self._refresh_responses(tau)

    def update_dive(self, dived: bool, saved: bool = False) -> None:
        """After a shot that passed within the keeper's reach: did it dive? (issue 21)

        With ``save_is_dive`` a save counts as a dive: the keeper reached the shot.
        """
        if not self.params.learn:
            return
        if self.params.save_is_dive:
            dived = dived or saved
        self._dives += float(dived)
        self._dive_trials += 1.0
        self.dive_belief = self._dives / self._dive_trials

    def update_reaction(self, gain: float) -> None:
        """After a shot: the keeper's move towards it over the ball's time, per full walk."""
        if not self.params.learn or not math.isfinite(gain):
            return
        self._reaction_sum += min(2.0, max(-1.0, gain))
        self._reaction_n += 1.0
        self.reaction = min(2.0, max(0.0, self._reaction_sum / self._reaction_n))

    def forget_trial(self) -> None:
        """After a trial: the learned keeper statistics times ``forget``, the priors kept.

        Exponential forgetting for a keeper that adapts: with f = ``forget``, each
        sum S = prior + data becomes prior + f * data, so a trial k trials ago
        weighs f^k. mobility, reaction and dive_belief are recomputed from the
        sums as their updates do. f = 1 changes nothing (not even a bit).
        """
        if self.params.learn and self.params.reset_trial:
            self._reset_eq13_eq14()
        f = self.params.forget
        if not self.params.learn or f >= 1.0:
            return
        mp, dp = self._follow_prior, self.params.dive_prior
        self._follow_xy = mp + f * (self._follow_xy - mp)
        self._follow_xx = mp + f * (self._follow_xx - mp)
        self.mobility = min(2.0, max(0.0, self._follow_xy / self._follow_xx))
        self._reaction_sum = dp + f * (self._reaction_sum - dp)
        self._reaction_n = dp + f * (self._reaction_n - dp)
        self.reaction = min(2.0, max(0.0, self._reaction_sum / self._reaction_n))
        self._dives = dp + f * (self._dives - dp)
        self._dive_trials = dp + f * (self._dive_trials - dp)
        self.dive_belief = self._dives / self._dive_trials

    def _reset_eq13_eq14(self) -> None:
        """``reset_trial``: eq. 13's responses and eq. 14's reachability as in the templates."""
        for t, (tactic, resp) in enumerate(
            zip(self.templates.tactics, self.responses, strict=True)
        ):
            resp.items = deque((row.copy() for row in tactic.responses), maxlen=resp.bound)
            resp.cache = np.array(resp.items).reshape(-1, 3)
            self._refresh_responses(t)
        self._pending.clear()
        self.rd.clear()
        self._diag.clear()
        for r in range(self.n_regions):
            self._refresh_cdf(r)

    def _learn_mobility(self, tau: int, lateral: float, span: float) -> None:
        """How far the keeper follows, against the templates' keeper (issue 21).

        Each measured segment of eq. 13 gives the keeper's lateral change o over
        ``span`` s and the change the templates expect of tau over that span,
        e = (tau's mean template lateral response) * span / n_bar. mobility is
        the least-squares gain of o on e, sum(e o) / sum(e^2), with a prior of
        ``mobility_prior`` mean template responses at gain 1: 1 for a keeper that
        follows as the templates' keeper (HAG) did, near 0 for one that does not
        follow (the estimate's noise averages out, as it does not in |o|), above
        1 for one that follows further. Clipped to [0, 2]. The open-shot case of
        the target test reads it.
        """
        e = float(self._template_lateral[tau]) * span / self.params.n_bar
        if e == 0.0:
            return
        self._follow_xy += e * lateral
        self._follow_xx += e * e
        self.mobility = min(2.0, max(0.0, self._follow_xy / self._follow_xx))

    def update_duration(self, tau: int, elapsed: float) -> None:
        """Eq. 6 with ``eq6_duration = "executed"``: the running mean of tau's run times."""
        if not self.params.learn or self.params.eq6_duration != "executed" or elapsed <= 0:
            return
        self._runs[tau] += 1.0
        self.exec_dt[tau] += (elapsed - self.exec_dt[tau]) / self._runs[tau]
        self._refresh_duration(tau)

    def update_reachability(self, rho_i: int, tau: int, rho_prime: int, rho_c: int) -> None:
        """Equation 14 with weight w, then clipped at 0 and normalised."""
        if not self.params.learn:
            return
        w = self.params.w
        key = (rho_i, tau, rho_prime)
        p = self.reach(rho_i, tau, rho_prime).copy()
        old_diag = p[rho_prime]
        if self.n_regions > 1:
            p -= w / (self.n_regions - 1)
            p[rho_c] += w + w / (self.n_regions - 1)
        np.clip(p, 0.0, None, out=p)
        p /= p.sum()
        self.rd[key] = p
        dk = (rho_i, tau)
        self._diag[dk] = self._diag.get(dk, float(self.n_regions)) + float(p[rho_prime] - old_diag)
        if 0 <= rho_i < self.n_regions:
            self._refresh_cdf(rho_i)

    # --- the tactic graph, for the fallback -----------------------------------------

    def descend(self, rho: int) -> Step | None:
        """The tactic of ``rho`` whose recorded target region is fewest hops from TR.

        Section 3.3.2's fallback, taken along the tactic graph instead of only
        among the sampled sequences: the shortest such tactic, or None when no
        tactic of ``rho`` gets nearer a target than ``rho`` itself is.
        """
        ts = self.region_tactics[rho] if 0 <= rho < self.n_regions else np.zeros(0, np.int64)
        if len(ts) == 0:
            return None
        h = self.hops[self.graph_next[ts]]
        best = float(h.min())
        if not np.isfinite(best) or best >= self.hops[rho]:
            return None
        cands = ts[h == best]
        t = int(cands[np.argmin(self.dt[cands])])
        return Step(t, rho, int(self.graph_next[t]))

    def _hops_to_target(self) -> np.ndarray:
        """Fewest tactics from each region to a target region (inf when none leads there)."""
        nxt_region = self._locate_many(self.target_z)
        self.graph_next = nxt_region
        edges: list[set[int]] = [set() for _ in range(self.n_regions)]
        for r, ts in enumerate(self.region_tactics):
            for t in ts:
                edges[r].add(int(np.asarray(nxt_region)[t]))
        hops = np.full(self.n_regions, np.inf)
        hops[self.is_target] = 0.0
        changed = True
        while changed:
            changed = False
            for r in range(self.n_regions):
                if edges[r]:
                    h = 1.0 + min(hops[e] for e in edges[r])
                    if h < hops[r]:
                        hops[r] = h
                        changed = True
        return hops
