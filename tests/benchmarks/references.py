"""Reference loops for the kernel speed ratios (tests/benchmarks/kernel_ratios.py): hand-written
numba loops of the same arithmetic as the harness's compiled kernels, for their default
configuration only.

Each kernel's speed is measured as a ratio to its reference run in the same process, so that the
machine's load cancels out. So that a ratio means something across commits, this module imports
nothing from poleharness and is never edited when a kernel gains options: a kernel that gets
slower shows as a falling ratio. The plant's packed constants `p`, its bounds, a decoder's edges
and a learner's initial weights and random draws are taken as plain arrays (data, laid out as the
harness packs them), never as code; a learner's other constants are its defaults, written here.

Unless its docstring says otherwise, a loop gives the kernel's floats (the same operations in the
same order), so a benchmark can check that both did the same work before timing them. Learners
learn from all-zero starts (table B.1's `barto`), restarting there after each collapse.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

TINY = float(np.finfo(np.float64).tiny)  # traces below the smallest normal double are flushed to 0
#: Anderson's (1989) input scales of (theta, theta_dot, x, x_dot): 12 deg, 115 deg/s, 2.4 m, 1.5 m/s.
SCALES = (0.20943951023931956, 2.007128639793479, 2.4, 1.5)


@njit(cache=True)
def cartpole(theta: float, theta_dot: float, x: float, x_dot: float, u: float, p: np.ndarray):
    """One Euler step of the cart-pole of eqs B.23-B.24 (the thesis's friction), `p` packed as
    (g, M, m, l, I, mu_p, mu_r, dt, friction, 1/(M+m), m l, mu_p/(m l), l (I/(m l^2) + 1), m/(M+m))."""
    g, length, mu_r, dt = p[0], p[3], p[6], p[7]
    inv_total, ml, mup_ml, l_inertia, m_frac = p[9], p[10], p[11], p[12], p[13]
    sin, cos = math.sin(theta), math.cos(theta)
    w2 = theta_dot * theta_dot
    sign = 1.0 if x_dot > 0.0 else (-1.0 if x_dot < 0.0 else 0.0)
    push = u - mu_r * sign
    theta_acc = (-mup_ml * theta_dot + g * sin + cos * inv_total * (push - ml * w2 * sin)) / (
        l_inertia - length * m_frac * cos * cos)
    x_acc = (push + ml * (theta_acc * cos - w2 * sin)) * inv_total
    return theta + dt * theta_dot, theta_dot + dt * theta_acc, x + dt * x_dot, x_dot + dt * x_acc


@njit(cache=True)
def outside(a: float, b: float, c: float, d: float, bounds: np.ndarray) -> bool:
    """Whether a state is not strictly inside its (4, 2) open bounds (NaN is outside)."""
    return not (bounds[0, 0] < a < bounds[0, 1] and bounds[1, 0] < b < bounds[1, 1]
                and bounds[2, 0] < c < bounds[2, 1] and bounds[3, 0] < d < bounds[3, 1])


@njit(cache=True)
def plant_steps(p: np.ndarray, steps: int) -> float:
    """`steps` cart-pole steps under a bang-bang push against the pole's lean, restarting from
    upright when the pole passes 12 degrees; the last angle (so the work is not optimised away)."""
    theta = theta_dot = x = x_dot = 0.0
    for _ in range(steps):
        u = 10.0 if theta + 0.1 * theta_dot > 0.0 else -10.0
        theta, theta_dot, x, x_dot = cartpole(theta, theta_dot, x, x_dot, u, p)
        if abs(theta) > 0.2094:
            theta = theta_dot = x = x_dot = 0.0
    return theta


@njit(cache=True)
def lorry(x: float, y: float, ts: float, phi: float, u: float, p: np.ndarray):
    """One step of Nguyen and Widrow's lorry backing at constant speed, the steering clipped to
    +-limit, phi wrapped to (-pi, pi]; `p` packed as (cab length, trailer length, speed, limit)."""
    dc, ds, r, limit = p[0], p[1], p[2], p[3]
    steer = min(max(u, -limit), limit) if u == u else u
    tc = ts + phi
    a = r * math.cos(steer)
    b = a * math.cos(tc - ts)
    c = a * math.sin(tc - ts)
    x2 = x - b * math.cos(ts)
    y2 = y - b * math.sin(ts)
    tc2 = math.atan2(dc * math.sin(tc) - r * math.cos(tc) * math.sin(steer),
                     dc * math.cos(tc) + r * math.sin(tc) * math.sin(steer))
    ts2 = math.atan2(ds * math.sin(ts) - c * math.cos(ts), ds * math.cos(ts) + c * math.sin(ts))
    phi2 = tc2 - ts2
    if phi2 > math.pi:
        phi2 -= 2.0 * math.pi
    elif phi2 <= -math.pi:
        phi2 += 2.0 * math.pi
    return x2, y2, ts2, phi2


@njit(cache=True)
def lorry_steps(p: np.ndarray, bounds: np.ndarray, start: np.ndarray, steps: int) -> float:
    """`steps` lorry steps steering +-0.5 rad against the hitch angle's excess over 0.3 rad,
    restarting from `start` when the lorry leaves its bounds; the last x."""
    x, y, ts, phi = start[0], start[1], start[2], start[3]
    for _ in range(steps):
        u = 0.5 if phi < 0.3 else -0.5
        x, y, ts, phi = lorry(x, y, ts, phi, u, p)
        if outside(x, y, ts, phi, bounds):
            x, y, ts, phi = start[0], start[1], start[2], start[3]
    return x


# --- fixed regulators ----------------------------------------------------------------------------


@njit(cache=True)
def linear_regulator(p: np.ndarray, bounds: np.ndarray, gains: np.ndarray, bias: float, start: np.ndarray,
                     steps: int):
    """One trial of the linear regulator u = b + k.s (figure 6.1; the `linear` learner's table B.4
    regulator) on the cart-pole from `start` for at most `steps` steps, stopped when the state
    leaves its open bounds: (steps taken, collapsed)."""
    theta, theta_dot, x, x_dot = start[0], start[1], start[2], start[3]
    for t in range(1, steps + 1):
        u = bias + gains[0] * theta + gains[1] * theta_dot + gains[2] * x + gains[3] * x_dot
        theta, theta_dot, x, x_dot = cartpole(theta, theta_dot, x, x_dot, u, p)
        if outside(theta, theta_dot, x, x_dot, bounds):
            return t, True
    return steps, False


@njit(cache=True)
def recorded_linear_regulator(p: np.ndarray, bounds: np.ndarray, gains: np.ndarray, bias: float,
                              start: np.ndarray, steps: int):
    """`linear_regulator` recording the state before each step and its force, and the last state
    (the `model-based` learner's regulated trial, unclipped): (steps, collapsed, states, forces)."""
    states, forces = np.empty((steps + 1, 4)), np.empty(steps)
    theta, theta_dot, x, x_dot = start[0], start[1], start[2], start[3]
    for t in range(1, steps + 1):
        u = bias + gains[0] * theta + gains[1] * theta_dot + gains[2] * x + gains[3] * x_dot
        states[t - 1, 0], states[t - 1, 1], states[t - 1, 2], states[t - 1, 3] = theta, theta_dot, x, x_dot
        forces[t - 1] = u
        theta, theta_dot, x, x_dot = cartpole(theta, theta_dot, x, x_dot, u, p)
        if outside(theta, theta_dot, x, x_dot, bounds):
            states[t, 0], states[t, 1], states[t, 2], states[t, 3] = theta, theta_dot, x, x_dot
            return t, True, states, forces
    states[steps, 0], states[steps, 1], states[steps, 2], states[steps, 3] = theta, theta_dot, x, x_dot
    return steps, False, states, forces


@njit(cache=True)
def mlp_regulator(p: np.ndarray, bounds: np.ndarray, w1: np.ndarray, w2: np.ndarray, start: np.ndarray,
                  steps: int):
    """One trial of the network regulator u = w2 . [tanh(W1 [s, 1]), 1] (W1: H x 5, bias last; w2:
    H + 1, bias last; the `supervised` learner's clone) from `start`: (steps taken, collapsed)."""
    theta, theta_dot, x, x_dot = start[0], start[1], start[2], start[3]
    hidden = w1.shape[0]
    for t in range(1, steps + 1):
        u = w2[hidden]
        for h in range(hidden):
            a = w1[h, 4]
            a += w1[h, 0] * theta
            a += w1[h, 1] * theta_dot
            a += w1[h, 2] * x
            a += w1[h, 3] * x_dot
            u += w2[h] * np.tanh(a)
        theta, theta_dot, x, x_dot = cartpole(theta, theta_dot, x, x_dot, u, p)
        if outside(theta, theta_dot, x, x_dot, bounds):
            return t, True
    return steps, False


# --- boxes learners ------------------------------------------------------------------------------


@njit(cache=True)
def box_of(theta: float, theta_dot: float, x: float, x_dot: float, edges: np.ndarray, offsets: np.ndarray,
           strides: np.ndarray, low: np.ndarray, high: np.ndarray) -> int:
    """The boxes decoder: the index of the box holding the state, -1 outside its bounds."""
    s = (theta, theta_dot, x, x_dot)
    box = 0
    for j in range(4):
        if not (low[j] < s[j] < high[j]):
            return -1
        k = 0
        for e in range(offsets[j], offsets[j + 1]):
            if s[j] < edges[e]:
                break
            k += 1
        box += k * strides[j]
    return box


@njit(cache=True)
def ase_ace(p: np.ndarray, bounds: np.ndarray, edges: np.ndarray, offsets: np.ndarray, strides: np.ndarray,
            low: np.ndarray, high: np.ndarray, noise: np.ndarray, steps: int):
    """`steps` learning steps of Barto et al.'s ASE/ACE (eqs 2.11-2.18; force 10 N, sigma 0.01,
    alpha 1000, beta 0.5, gamma 0.95, delta 0.9, lambda 0.8, both traces reset at a collapse) over
    the boxes decoder from all zeros, restarting after each collapse, N(0, 1) draws from `noise`
    in turn: (collapses, w, v)."""
    n = 1
    for j in range(4):
        n *= offsets[j + 1] - offsets[j] + 1
    w, v, e, xbar = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
    delta, lam = 0.9, 0.8
    theta = theta_dot = x = x_dot = 0.0
    box = box_of(theta, theta_dot, x, x_dot, edges, offsets, strides, low, high)
    collapses = 0
    for t in range(steps):
        s = 0.01 * noise[t % noise.shape[0]] + w[box]
        y = 1.0 if s >= 0.0 else -1.0
        e[box] += (1.0 - delta) * y
        xbar[box] += 1.0 - lam
        p_prev = v[box]
        theta, theta_dot, x, x_dot = cartpole(theta, theta_dot, x, x_dot, 10.0 * y, p)
        failed = not (bounds[0, 0] < theta < bounds[0, 1] and bounds[2, 0] < x < bounds[2, 1])
        box = -1 if failed else box_of(theta, theta_dot, x, x_dot, edges, offsets, strides, low, high)
        failed = box < 0
        r_hat = (-1.0 if failed else 0.95 * v[box]) - p_prev
        a, b = 1000.0 * r_hat, 0.5 * r_hat
        for i in range(n):
            w[i] += a * e[i]
            v[i] += b * xbar[i]
            e[i] *= delta
            if abs(e[i]) < TINY:
                e[i] = 0.0
            xbar[i] *= lam
            if xbar[i] < TINY:
                xbar[i] = 0.0
        if failed:
            collapses += 1
            e[:] = 0.0
            xbar[:] = 0.0
            theta = theta_dot = x = x_dot = 0.0
            box = box_of(theta, theta_dot, x, x_dot, edges, offsets, strides, low, high)
    return collapses, w, v


@njit(cache=True)
def _larger(a: float, b: float) -> int:
    """0 if a > b, 1 if b > a, a tie broken by numba's generator."""
    if a > b:
        return 0
    if b > a:
        return 1
    return np.random.randint(0, 2)


@njit(cache=True)
def q_boxes(p: np.ndarray, bounds: np.ndarray, edges: np.ndarray, offsets: np.ndarray, strides: np.ndarray,
            low: np.ndarray, high: np.ndarray, seeds: np.ndarray, steps: int):
    """`steps` learning steps of the two-merit controller (eqs 2.20-2.23; force 10 N, lambda 0.8,
    gamma 0.95, beta 0.5, p(t - 1) re-read with the current merits, both traces reset at a
    collapse) over the boxes decoder, numba's generator seeded with seeds[k] at the start of trial
    k for the ties: (collapses, merits)."""
    n = 1
    for j in range(4):
        n *= offsets[j + 1] - offsets[j] + 1
    merit, trace = np.zeros((2, n)), np.zeros((2, n))
    lam, gamma, beta = 0.8, 0.95, 0.5
    theta = theta_dot = x = x_dot = 0.0
    collapses = 0
    np.random.seed(seeds[0])
    box = box_of(theta, theta_dot, x, x_dot, edges, offsets, strides, low, high)
    action = _larger(merit[0, box], merit[1, box])
    for _ in range(steps):
        theta, theta_dot, x, x_dot = cartpole(theta, theta_dot, x, x_dot, 10.0 if action == 1 else -10.0, p)
        failed = outside(theta, theta_dot, x, x_dot, bounds)
        nxt = box_of(theta, theta_dot, x, x_dot, edges, offsets, strides, low, high)
        ended = failed or nxt < 0
        trace[action, box] += 1.0 - lam
        old = merit[action, box]
        if ended:
            following, merit_now = action, 0.0
        else:
            following = _larger(merit[0, nxt], merit[1, nxt])
            merit_now = merit[following, nxt]
        g = beta * ((-1.0 if ended else 0.0) + gamma * merit_now - old)
        for a in range(2):
            for i in range(n):
                merit[a, i] += g * trace[a, i]
                decayed = lam * trace[a, i]
                trace[a, i] = decayed if decayed >= TINY and not ended else 0.0
        box, action = nxt, following
        if failed:
            collapses += 1
            theta = theta_dot = x = x_dot = 0.0
            np.random.seed(seeds[collapses % seeds.shape[0]])
            box = box_of(theta, theta_dot, x, x_dot, edges, offsets, strides, low, high)
            action = _larger(merit[0, box], merit[1, box])
    return collapses, merit


@njit(cache=True)
def random_boxes(p: np.ndarray, bounds: np.ndarray, edges: np.ndarray, offsets: np.ndarray, strides: np.ndarray,
                 low: np.ndarray, high: np.ndarray, tables: np.ndarray, steps: int) -> int:
    """`steps` steps of fixed boxes policies, trial k's force in each box from row k of `tables`
    in turn (the last entry the force outside every box), no learning: the collapses."""
    theta = theta_dot = x = x_dot = 0.0
    collapses = 0
    for _ in range(steps):
        box = box_of(theta, theta_dot, x, x_dot, edges, offsets, strides, low, high)
        u = tables[collapses % tables.shape[0], box]
        theta, theta_dot, x, x_dot = cartpole(theta, theta_dot, x, x_dot, u, p)
        if outside(theta, theta_dot, x, x_dot, bounds):
            collapses += 1
            theta = theta_dot = x = x_dot = 0.0
    return collapses


# --- network learners ----------------------------------------------------------------------------


@njit(cache=True)
def _scaled_into(theta: float, theta_dot: float, x: float, x_dot: float, m: np.ndarray, half: np.ndarray,
                 out: np.ndarray) -> None:
    """Anderson's inputs (s + m) / (2 m), `half` holding 1 / (2 m)."""
    out[0] = (theta + m[0]) * half[0]
    out[1] = (theta_dot + m[1]) * half[1]
    out[2] = (x + m[2]) * half[2]
    out[3] = (x_dot + m[3]) * half[3]


@njit(cache=True)
def _full_logsig(w: np.ndarray, hidden: int, x: np.ndarray, bias: float, z: np.ndarray) -> float:
    """The output activation of a one-output network with log-sigmoid hidden nodes and direct
    input links, flat (W1 | W2 | W3, each node's bias weight multiplying `bias`); hidden outputs
    into z."""
    n_in = x.shape[0]
    row = n_in + 1
    for h in range(hidden):
        a = 0.0
        for i in range(n_in):
            a += w[h * row + i] * x[i]
        a += w[h * row + n_in] * bias
        z[h] = 1.0 / (1.0 + math.exp(-a))
    b = hidden * row
    s = 0.0
    for h in range(hidden):
        s += w[b + h] * z[h]
    s += w[b + hidden] * bias
    for i in range(n_in):
        s += w[b + hidden + 1 + i] * x[i]
    return s


@njit(cache=True)
def _full_logsig_sign_gradient(w: np.ndarray, hidden: int, x: np.ndarray, bias: float, z: np.ndarray,
                               g: np.ndarray) -> None:
    """d(output activation)/dw of `_full_logsig` into g, each hidden node's factor taking the sign
    of its output weight (Anderson 1989)."""
    n_in = x.shape[0]
    row = n_in + 1
    b = hidden * row
    for h in range(hidden):
        c = -1.0 if w[b + h] < 0.0 else 1.0
        f = z[h] * (1.0 - z[h]) * c
        for i in range(n_in):
            g[h * row + i] = f * x[i]
        g[h * row + n_in] = f * bias
    for h in range(hidden):
        g[b + h] = z[h]
    g[b + hidden] = bias
    for i in range(n_in):
        g[b + hidden + 1 + i] = x[i]


@njit(cache=True)
def _finite(w: np.ndarray) -> bool:
    """Whether the weights' sum is finite."""
    total = 0.0
    for i in range(w.shape[0]):
        total += w[i]
    return math.isfinite(total)


@njit(cache=True)
def anderson_ac(p: np.ndarray, bounds: np.ndarray, wc: np.ndarray, wa: np.ndarray, draws: np.ndarray,
                steps: int) -> int:
    """`steps` learning steps of Anderson's (1989) actor and critic networks (5 log-sigmoid hidden
    nodes and direct links each, constant input 0.5, the critic's rates 0.05 hidden / 0.2 output,
    the actor's 0.2 / 1.0, gamma 0.9, lambda 0, sign-of-weight hidden updates, force 10 N, an update
    that makes a weight non-finite undone and the next force NaN) from weights wc, wa (updated in
    place), the U(0, 1) action draws from `draws` in turn: the collapses."""
    hidden, n = 5, wc.shape[0]
    m = np.array(SCALES)
    half = 1.0 / (2.0 * m)
    x, xn = np.zeros(4), np.zeros(4)
    yc, ycn, za = np.zeros(hidden), np.zeros(hidden), np.zeros(hidden)
    gc, ga, ec, keep_c, keep_a = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
    theta = theta_dot = x_pos = x_dot = 0.0
    diverged, collapses = False, 0
    for t in range(steps):
        _scaled_into(theta, theta_dot, x_pos, x_dot, m, half, x)
        v = _full_logsig(wc, hidden, x, 0.5, yc)
        pr = 1.0 / (1.0 + math.exp(-_full_logsig(wa, hidden, x, 0.5, za)))
        q = 1.0 if draws[t % draws.shape[0]] <= pr else 0.0
        u = math.nan if diverged else (10.0 if q == 1.0 else -10.0)
        theta, theta_dot, x_pos, x_dot = cartpole(theta, theta_dot, x_pos, x_dot, u, p)
        failed = outside(theta, theta_dot, x_pos, x_dot, bounds)
        keep_c[:] = wc
        keep_a[:] = wa
        _scaled_into(theta, theta_dot, x_pos, x_dot, m, half, xn)
        v_next = _full_logsig(wc, hidden, xn, 0.5, ycn)
        r_hat = -1.0 - v if failed else 0.0 + 0.9 * v_next - v
        _full_logsig_sign_gradient(wc, hidden, x, 0.5, yc, gc)
        for i in range(n):
            ec[i] = gc[i]
        for i in range(n):
            wc[i] += ((0.05 if i < 5 * hidden else 0.2) * r_hat) * ec[i]
        _full_logsig_sign_gradient(wa, hidden, x, 0.5, za, ga)
        advantage = r_hat * (q - pr)
        for i in range(n):
            wa[i] += ((0.2 if i < 5 * hidden else 1.0) * advantage) * ga[i]
        if not (_finite(wc) and _finite(wa)):
            wc[:] = keep_c
            wa[:] = keep_a
            diverged = True
        if failed:
            collapses += 1
            theta = theta_dot = x_pos = x_dot = 0.0
            ec[:] = 0.0
            diverged = False
    return collapses


@njit(cache=True)
def _q_values(w: np.ndarray, hidden: int, x: np.ndarray, z: np.ndarray, q: np.ndarray) -> None:
    """The two linear outputs of a network with log-sigmoid hidden nodes, biases and direct links
    (W1 | W2 | W3 flat) into q, hidden outputs into z."""
    n_in = x.shape[0]
    row = n_in + 1
    for h in range(hidden):
        a = 0.0
        for i in range(n_in):
            a += w[h * row + i] * x[i]
        a += w[h * row + n_in] * 1.0
        z[h] = 1.0 / (1.0 + math.exp(-a))
    b = hidden * row
    d = b + 2 * (hidden + 1)
    for o in range(2):
        s = 0.0
        for h in range(hidden):
            s += w[b + o * (hidden + 1) + h] * z[h]
        s += w[b + o * (hidden + 1) + hidden]
        for i in range(n_in):
            s += w[d + o * n_in + i] * x[i]
        q[o] = s


@njit(cache=True)
def anderson_q(p: np.ndarray, bounds: np.ndarray, w: np.ndarray, draws: np.ndarray, steps: int):
    """`steps` learning steps of Anderson's (1993) Q-learning network (20 log-sigmoid hidden nodes,
    two linear outputs, direct links; rates 0.05 hidden / 0.2 output, gamma 0.9, lambda 0, epsilon
    0.05 greedy, force 10 N) with sensitivity restarting (decay 0.999, threshold 0.01, error 0.5,
    scale 5), an update that makes a weight non-finite undone, from weights w (updated in place),
    five U(0, 1) draws a step from `draws` in turn (the exploration's, then a restart's
    direction): (collapses, restarts)."""
    hidden, n = 20, w.shape[0]
    row = 5
    b = hidden * row
    m = np.array(SCALES)
    half = 1.0 / (2.0 * m)
    x, xn = np.zeros(4), np.zeros(4)
    z, zn, q, qn = np.zeros(hidden), np.zeros(hidden), np.zeros(2), np.zeros(2)
    g, e, keep = np.zeros(n), np.zeros(n), np.zeros(n)
    sens = np.full(hidden, 2.0 * 0.01 + 1.0)
    fade = 0.999
    theta = theta_dot = x_pos = x_dot = 0.0
    diverged, collapses, restarts = False, 0, 0
    for t in range(steps):
        c = (5 * t) % draws.shape[0]
        _scaled_into(theta, theta_dot, x_pos, x_dot, m, half, x)
        _q_values(w, hidden, x, z, q)
        draw = draws[c]
        if draw < 0.05:
            action = 0 if draw < 0.5 * 0.05 else 1
        else:
            action = 0 if q[0] >= q[1] else 1
        q_t = q[action]
        u = math.nan if diverged else (10.0 if action == 1 else -10.0)
        theta, theta_dot, x_pos, x_dot = cartpole(theta, theta_dot, x_pos, x_dot, u, p)
        failed = outside(theta, theta_dot, x_pos, x_dot, bounds)
        keep[:] = w
        _scaled_into(theta, theta_dot, x_pos, x_dot, m, half, xn)
        _q_values(w, hidden, xn, zn, qn)
        best = qn[0] if qn[0] >= qn[1] else qn[1]
        delta = -1.0 - q_t if failed else 0.0 + 0.9 * best - q_t
        out = b + action * (hidden + 1)
        for k in range(b, n):
            g[k] = 0.0
        for h in range(hidden):
            f = w[out + h] * (z[h] * (1.0 - z[h]))
            for i in range(4):
                g[h * row + i] = f * x[i]
            g[h * row + 4] = f
            g[out + h] = z[h]
        g[out + hidden] = 1.0
        for i in range(4):
            g[b + 2 * (hidden + 1) + action * 4 + i] = x[i]
        for k in range(n):
            e[k] = g[k]
        for k in range(n):
            w[k] += ((0.05 if k < b else 0.2) * delta) * e[k]
        low, weakest = math.inf, 0
        for h in range(hidden):
            s = z[h] * (1.0 - z[h]) * (abs(w[b + h]) + abs(w[b + hidden + 1 + h]))
            sens[h] = fade * sens[h] + (1.0 - fade) * s
            if sens[h] < low:
                low, weakest = sens[h], h
        if abs(delta) > 0.5 and low < 0.01:
            s = 0.0
            for i in range(4):
                wi = (2.0 * draws[c + 1 + i] - 1.0) * 5.0
                w[weakest * row + i] = wi
                s += wi * x[i]
            w[weakest * row + 4] = -s
            for o in range(2):
                w[b + o * (hidden + 1) + weakest] = 0.0
            e[weakest * row:(weakest + 1) * row] = 0.0
            sens[weakest] = 0.01
            restarts += 1
        if not _finite(w):
            w[:] = keep
            diverged = True
        if failed:
            collapses += 1
            theta = theta_dot = x_pos = x_dot = 0.0
            e[:] = 0.0
            diverged = False
    return collapses, restarts


@njit(cache=True)
def _tanh_logistic(w1: np.ndarray, w2: np.ndarray, v: np.ndarray, z: np.ndarray) -> float:
    """logistic(w2 . [tanh(W1 [v, 1]), 1]) (W1: H x (I + 1), bias last; w2: H + 1, bias last);
    hidden outputs into z."""
    n_in, hidden = v.shape[0], w1.shape[0]
    a2 = w2[hidden]
    for h in range(hidden):
        a = w1[h, n_in]
        for i in range(n_in):
            a += w1[h, i] * v[i]
        z[h] = math.tanh(a)
        a2 += w2[h] * z[h]
    return 1.0 / (1.0 + math.exp(-a2))


@njit(cache=True)
def _tanh_logistic_descent(w1: np.ndarray, w2: np.ndarray, v: np.ndarray, z: np.ndarray, target: float,
                           eta: float) -> None:
    """One gradient-descent step of rate eta on 1/2 (`_tanh_logistic`(v) - target)^2."""
    n_in, hidden = v.shape[0], w1.shape[0]
    o = _tanh_logistic(w1, w2, v, z)
    d = eta * (o - target) * o * (1.0 - o)
    for h in range(hidden):
        dz = d * w2[h] * (1.0 - z[h] * z[h])
        w2[h] -= d * z[h]
        for i in range(n_in):
            w1[h, i] -= dz * v[i]
        w1[h, n_in] -= dz
    w2[hidden] -= d


@njit(cache=True)
def _clipped_linear(cw: np.ndarray, s: np.ndarray, z: float):
    """The linear controller's (u, du/da): u = clip(b + k.s + 1 N z, +-10 N), du/da 0 where clipped."""
    a = cw[4]
    for j in range(4):
        a += cw[j] * s[j]
    u = a + 1.0 * z
    if u > 10.0:
        return 10.0, 0.0
    if u < -10.0:
        return -10.0, 0.0
    return u, 1.0


@njit(cache=True)
def _descend_controller(cw: np.ndarray, s: np.ndarray, eta: float, dp_du: float, slope: float) -> None:
    """Gradient descent of rate eta on the prediction for the linear controller, seeded with
    dp/d(u / 10 N)."""
    c = eta * dp_du * slope / 10.0
    for j in range(4):
        cw[j] -= c * s[j]
    cw[4] -= c


@njit(cache=True)
def _sign(v: float) -> float:
    return 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)


@njit(cache=True)
def forward_model(p: np.ndarray, bounds: np.ndarray, w1: np.ndarray, w2: np.ndarray, noise: np.ndarray,
                  steps: int):
    """`steps` learning steps of Jordan and Jacobs's forward model (section 4.1.5: the coded state
    and the action into 5 tanh hidden nodes and a logistic output; eq 4.7's targets, rate 0.2)
    training a linear controller (rate 2.0, N(0, 1 N^2) noise on its force, clipped to +-10 N),
    from model weights W1, w2 (updated in place) and a zero controller, N(0, 1) draws from `noise`
    in turn: (collapses, controller weights)."""
    inv = 1.0 / np.array(SCALES)
    v, v_prev, s = np.zeros(9), np.zeros(9), np.zeros(4)
    z, cw = np.zeros(w1.shape[0]), np.zeros(5)
    theta = theta_dot = x = x_dot = 0.0
    has_prev, collapses = False, 0
    for t in range(steps):
        s[0], s[1], s[2], s[3] = theta * inv[0], theta_dot * inv[1], x * inv[2], x_dot * inv[3]
        v[0], v[1], v[2], v[3] = abs(s[2]), _sign(x), abs(s[3]), _sign(x_dot)
        v[4], v[5], v[6], v[7] = abs(s[0]), _sign(theta), abs(s[1]), _sign(theta_dot)
        u, slope = _clipped_linear(cw, s, noise[t % noise.shape[0]])
        v[8] = u / 10.0
        pr = _tanh_logistic(w1, w2, v, z)
        g = 0.0
        for h in range(w1.shape[0]):
            g += w2[h] * (1.0 - z[h] * z[h]) * w1[h, 8]
        _descend_controller(cw, s, 2.0, pr * (1.0 - pr) * g, slope)
        if has_prev:
            _tanh_logistic_descent(w1, w2, v_prev, z, pr / (1.0 + pr), 0.2)
        theta, theta_dot, x, x_dot = cartpole(theta, theta_dot, x, x_dot, u, p)
        if outside(theta, theta_dot, x, x_dot, bounds):
            _tanh_logistic_descent(w1, w2, v, z, 1.0, 0.2)
            has_prev = False
            collapses += 1
            theta = theta_dot = x = x_dot = 0.0
        else:
            v_prev[:] = v
            has_prev = True
    return collapses, cw


@njit(cache=True)
def brody(p: np.ndarray, bounds: np.ndarray, w1: np.ndarray, w2: np.ndarray, w3: np.ndarray, e1: np.ndarray,
          e2: np.ndarray, noise: np.ndarray, steps: int):
    """`steps` learning steps of Brody's (1992) three networks (section 4.1.6): the frozen world
    model W (W1: H x 6 tanh, W2: 4 x (H + 1) and direct links W3: 4 x 5, predicting the scaled
    change of state), the evaluator E (W1 e1: 5 x 5 tanh, logistic output e2, updated in place; TD
    on the predicted states towards eq 4.7's targets, rate 1.0) and a linear controller (rate
    0.2, noise and clip as `forward_model`) descending E(s + W(s, u)): (collapses, controller)."""
    inv = 1.0 / np.array(SCALES)
    hidden = w1.shape[0]
    inp, zw, ze = np.zeros(5), np.zeros(hidden), np.zeros(e1.shape[0])
    s_hat, dw_du, pending, observed, cw = np.zeros(4), np.zeros(4), np.zeros(4), np.zeros(4), np.zeros(5)
    theta = theta_dot = x = x_dot = 0.0
    has_prev, collapses = False, 0
    for t in range(steps):
        inp[0], inp[1], inp[2], inp[3] = theta * inv[0], theta_dot * inv[1], x * inv[2], x_dot * inv[3]
        u, slope = _clipped_linear(cw, inp, noise[t % noise.shape[0]])
        inp[4] = u / 10.0
        for h in range(hidden):
            a = w1[h, 5]
            for i in range(5):
                a += w1[h, i] * inp[i]
            zw[h] = math.tanh(a)
        for j in range(4):
            o = w2[j, hidden]
            for h in range(hidden):
                o += w2[j, h] * zw[h]
            for i in range(5):
                o += w3[j, i] * inp[i]
            s_hat[j] = inp[j] + o
        for j in range(4):
            d = w3[j, 4]
            for h in range(hidden):
                d += w2[j, h] * (1.0 - zw[h] * zw[h]) * w1[h, 4]
            dw_du[j] = d
        pr = _tanh_logistic(e1, e2, s_hat, ze)
        g = 0.0
        for j in range(4):
            d = 0.0
            for h in range(e1.shape[0]):
                d += e2[h] * (1.0 - ze[h] * ze[h]) * e1[h, j]
            g += d * dw_du[j]
        _descend_controller(cw, inp, 0.2, pr * (1.0 - pr) * g, slope)
        if has_prev:
            _tanh_logistic_descent(e1, e2, pending, ze, pr / (1.0 + pr), 1.0)
        theta, theta_dot, x, x_dot = cartpole(theta, theta_dot, x, x_dot, u, p)
        observed[0], observed[1] = theta * inv[0], theta_dot * inv[1]
        observed[2], observed[3] = x * inv[2], x_dot * inv[3]
        if outside(theta, theta_dot, x, x_dot, bounds):
            _tanh_logistic_descent(e1, e2, s_hat, ze, 1.0, 1.0)
            has_prev = False
            collapses += 1
            theta = theta_dot = x = x_dot = 0.0
        else:
            pending[:] = s_hat
            has_prev = True
    return collapses, cw


# --- the network library and the predictor's search -----------------------------------------------


@njit(cache=True)
def mlp_sse_gradient(w: np.ndarray, x: np.ndarray, t: np.ndarray, hidden: int, g: np.ndarray) -> float:
    """The sum-of-squares error 0.5 sum (o - t)^2 of a one-hidden-layer logistic network with one
    linear output (w: W1 row by row with each row's bias last, then W2 with its bias last) over the
    patterns x, and its gradient by back-propagation into g; returns the error."""
    patterns, n_in = x.shape
    a = hidden * (n_in + 1)
    g[:] = 0.0
    z = np.empty(hidden)
    f = 0.0
    for r in range(patterns):
        o = w[a + hidden]
        for h in range(hidden):
            s = w[h * (n_in + 1) + n_in]
            for i in range(n_in):
                s += w[h * (n_in + 1) + i] * x[r, i]
            z[h] = 1.0 / (1.0 + np.exp(-s))
            o += w[a + h] * z[h]
        err = o - t[r]
        f += 0.5 * err * err
        g[a + hidden] += err
        for h in range(hidden):
            g[a + h] += err * z[h]
            d = err * w[a + h] * z[h] * (1.0 - z[h])
            for i in range(n_in):
                g[h * (n_in + 1) + i] += d * x[r, i]
            g[h * (n_in + 1) + n_in] += d
    return f


@njit(cache=True)
def mlp_sse_descent(w: np.ndarray, x: np.ndarray, t: np.ndarray, hidden: int, eta: float, times: int) -> float:
    """`times` steps of gradient descent w -= eta grad on `mlp_sse_gradient` (w updated in place);
    the last error. The same values as the library's passes to rounding (they sum through BLAS)."""
    g = np.empty(w.shape[0])
    f = 0.0
    for _ in range(times):
        f = mlp_sse_gradient(w, x, t, hidden, g)
        for k in range(w.shape[0]):
            w[k] -= eta * g[k]
    return f


@njit(cache=True)
def quickprop_search(w1: np.ndarray, w2: np.ndarray, start: np.ndarray, gamma: float, mu: float, eta: float,
                     iterations: int) -> float:
    """`iterations` steps of Fahlman's quickprop (growth bound mu, gradient term eta) minimising
    0.5 gamma |p|^2 - q(p), q a one-hidden-layer logistic network with one linear output (w1: H x
    (I + 1), bias last; w2: H + 1, bias last), from `start`; the last value. The same work as the
    predictor's compiled search, not its floats: one forward pass an evaluation (the search makes a
    second for the input derivatives), plainly summed, without its flop budget's checks."""
    n, hidden = start.size, w2.size - 1
    p, g, g_prev, dw = start.copy(), np.empty(n), np.zeros(n), np.zeros(n)
    z = np.empty(hidden)
    f = 0.0
    for it in range(iterations + 1):
        q = w2[hidden]
        for h in range(hidden):
            s = w1[h, n]
            for i in range(n):
                s += w1[h, i] * p[i]
            z[h] = 1.0 / (1.0 + np.exp(-s))
            q += w2[h] * z[h]
        pp = 0.0
        for i in range(n):
            pp += p[i] * p[i]
        f = 0.5 * gamma * pp - q
        for i in range(n):
            dq = 0.0
            for h in range(hidden):
                dq += w2[h] * z[h] * (1.0 - z[h]) * w1[h, i]
            g[i] = gamma * p[i] - dq
        if it == iterations:
            break
        for i in range(n):
            den = g_prev[i] - g[i]
            step = (g[i] / den if den != 0.0 else 0.0) * dw[i]
            bound = abs(mu * dw[i])
            step = min(max(step, -bound), bound)
            if g[i] * dw[i] < 0.0 or dw[i] == 0.0:
                step -= eta * g[i]
            dw[i] = step
            p[i] += step
            g_prev[i] = g[i]
    return f
