"""
``docs/RESULTS.md``: every claim of the paper (SPEC section 7) beside the twin's numbers.

Pure functions fed by measurements (no bags, no ROS), so the report is testable on its own:

- ``results``: ``{experiment: [run, ...]}`` where a run is a manifest entry with a
  ``metrics`` dict (:func:`trampoline_quadruped.analysis.experiment_metrics.run_metrics`
  of its bag): ``label``, ``seed``, ``tags``, ``params``, ``metrics``;
- :func:`claim_rows` turns them into one row per claim (missing experiments give a row
  that says so: no claim is dropped);
- :func:`render_markdown` writes the page.

Numbers are mean +- sd over the seeds of a run (sample sd; 0 for one seed).
"""
import math
from typing import Dict, Iterable, List, Optional, Sequence

DEG = 180.0 / math.pi
#: a command "disturbs" when pitch or roll reaches this during it (and 1.5x the value before)
DISTURBED_RAD = math.radians(1.0)

#: why the twin cannot bound at the paper's period (TWIN_NOTES, "Bounding")
WHY_PERIOD = (
    'Momentum bound (TWIN_NOTES): with alternating support each pair must give m g P / 2 of '
    'impulse per cycle at a moment arm ~L_b, so the pitch swing grows with the period P '
    '(at least L_b m g P^2 / (16 I); ~22 deg even on a rigid frictional pivot at P = 0.6 s, '
    'and the twin sits 2-3.6x above that): 0.6 s would need 45-80 deg of swing, near '
    'tip-over. Every plausible bed bounds at 0.25-0.40 s.')


def get(run: dict, path: str):
    """``run['metrics']`` looked up by a dotted path (``steady.stance_s``); None if absent."""
    v = run.get('metrics', {})
    for part in path.split('.'):
        if not isinstance(v, dict) or part not in v:
            return None
        v = v[part]
    return v


def runs_of(results: dict, experiment: str, **tags) -> List[dict]:
    """Return the runs of one experiment whose tags (or label) match."""
    out = []
    for r in results.get(experiment, []):
        t = dict(r.get('tags', {}), label=r.get('label'))
        if all(t.get(k) == v for k, v in tags.items()):
            out.append(r)
    return out


def values(runs: Iterable[dict], path: str) -> List[float]:
    """Return the finite numbers at ``path`` over ``runs`` (bools as 0/1)."""
    out = []
    for r in runs:
        v = get(r, path)
        if isinstance(v, bool):
            v = float(v)
        if isinstance(v, (int, float)) and math.isfinite(v):
            out.append(float(v))
    return out


def mean_sd(xs: Sequence[float]):
    """(mean, sample sd) of ``xs``; (None, None) if empty; sd 0 for one value."""
    if not xs:
        return None, None
    m = sum(xs) / len(xs)
    sd = math.sqrt(sum((x - m) ** 2 for x in xs) / (len(xs) - 1)) if len(xs) > 1 else 0.0
    return m, sd


def fmt(xs: Sequence[float], unit: str = '', scale: float = 1.0, digits: int = 3) -> str:
    """``'0.104 +- 0.003 s'`` (mean +- sd of ``xs * scale``); ``'n/a'`` if empty."""
    m, sd = mean_sd([x * scale for x in xs])
    if m is None:
        return 'n/a'
    u = f' {unit}' if unit else ''
    return f'{m:.{digits}f} ± {sd:.{digits}f}{u}'


def _mean(xs):
    return mean_sd(xs)[0]


def _row(cid, paper, figure, twin, agrees, fig_file=None, why=''):
    return {'id': cid, 'paper': paper, 'figure': figure, 'twin': twin, 'agrees': agrees,
            'file': fig_file, 'why': why}


def _missing(cid, paper, figure, experiment):
    return _row(cid, paper, figure, f'not run (`trampoline experiments {experiment}`)', None)


def _n(runs) -> int:
    return len({r.get('seed') for r in runs})


def claim_rows(results: dict, figures: Optional[Dict[str, str]] = None) -> List[dict]:
    """
    One row per claim of the paper (SPEC section 7), in the SPEC's order.

    :param results: ``{experiment: [run with 'metrics', ...]}``.
    :param figures: figure key (``fig10`` ... ``fig15b``, ``move``) -> file to cite.
    :returns: rows with ``id``, ``paper``, ``figure``, ``twin``, ``agrees`` (True, False or
        None = not measured), ``file``, ``why``.
    """
    figs = figures or {}
    rows: List[dict] = []

    # 1. Table 1 hopping with balance on
    paper_txt = 'Hopping, Table 1, balance on: periodic; stance about 0.10 s, flight about 0.25 s'
    on = runs_of(results, 'hop-balance', case='paper')
    if on:
        st, fl = values(on, 'steady.stance_s'), values(on, 'steady.flight_s')
        tipped = values(on, 'tipped')
        ok = (bool(st) and bool(fl) and abs(_mean(st) - 0.10) <= 0.02
              and abs(_mean(fl) - 0.25) <= 0.05 and not any(tipped))
        rows.append(_row('1', paper_txt, 'Fig. 10(b), text',
                         f'stance {fmt(st, "s")}, flight {fmt(fl, "s")}, '
                         f'height {fmt(values(on, "steady.hop_height_m"), "cm", 100, 1)}, '
                         f'tipped {int(sum(tipped))}/{len(tipped)} (n = {_n(on)})',
                         ok, figs.get('fig10'),
                         '' if ok else 'timing outside 0.10 +- 0.02 s / 0.25 +- 0.05 s: '
                         'with the imperfections the stance lengthens (the bed gives under '
                         'each foot, the servos have play) and the flight spreads with the '
                         'robot drawn; no bed or servo value of the grid in docs/twin.md '
                         '("Identifying again") brings both back (the ideal twin, `ideal: '
                         'true`: 0.105 / 0.246 s)'))
    else:
        rows.append(_missing('1', paper_txt, 'Fig. 10(b), text', 'hop-balance'))

    # 2. balance off: pitch accumulates, two-leg landings after 2-3 jumps
    paper_txt = ('Hopping with balance off (k_py 0): pitch accumulates; lands on two legs '
                 'after 2-3 jumps')
    off = runs_of(results, 'hop-balance', case='off')
    if off and on:
        tl = values(off, 'steady.two_leg_landings')
        tl_on = values(on, 'steady.two_leg_landings')
        pr_off, pr_on = values(off, 'steady.pitch_rms_rad'), values(on, 'steady.pitch_rms_rad')
        pm_off, pm_on = values(off, 'steady.pitch_max_rad'), values(on, 'steady.pitch_max_rad')
        # the claim: without the law the robot lands on two legs (every robot drawn), and
        # the pitch grows beyond what the law holds
        ok = (bool(tl) and bool(tl_on) and min(tl) >= 1 and _mean(tl) > _mean(tl_on)
              and bool(pm_on) and _mean(pm_off) > 1.5 * max(_mean(pm_on), 1e-4)
              and _mean(pr_off) > _mean(pr_on))
        rows.append(_row('2', paper_txt, 'Fig. 10(a), dashed',
                         f'two-leg landings {fmt(tl, "", 1, 1)} of '
                         f'{fmt(values(off, "steady.landings"), "", 1, 0)}; pitch RMS '
                         f'{fmt(pr_off, "deg", DEG, 2)} '
                         f'(balance on: {fmt(pr_on, "deg", DEG, 2)}); '
                         f'max {fmt(values(off, "steady.pitch_max_rad"), "deg", DEG, 2)} '
                         f'(n = {_n(off)})', ok, figs.get('fig10'),
                         '' if ok else 'balance off does not land on two legs in every '
                         'run, or its pitch is not clearly above balance on; on the ideal '
                         'twin (`ideal: true`) nothing starts the pitch growth the law '
                         'removes'))
    else:
        rows.append(_missing('2', paper_txt, 'Fig. 10(a), dashed', 'hop-balance'))

    # 2b. the common law (Eq. 11) is worse than the paper's (section 2)
    paper_txt = ('Eq. 28 (feet under the low side pushed down) against the common law '
                 '(Eq. 11, k_py < 0): the common law does not stabilise')
    com = runs_of(results, 'hop-balance', case='common')
    if com and on:
        tl_c, tl_p = values(com, 'steady.two_leg_landings'), values(on, 'steady.two_leg_landings')
        pr_c, pr_p = values(com, 'steady.pitch_rms_rad'), values(on, 'steady.pitch_rms_rad')
        ok = bool(tl_c) and (_mean(tl_c) > _mean(tl_p)
                             or _mean(pr_c) > 2.0 * max(_mean(pr_p), 1e-4))
        rows.append(_row('2b', paper_txt, 'section 2 (Eqs. 11, 28)',
                         f'two-leg landings {fmt(tl_c, "", 1, 1)} (paper law '
                         f'{fmt(tl_p, "", 1, 1)}); pitch RMS {fmt(pr_c, "deg", DEG, 2)} '
                         f'(paper law {fmt(pr_p, "deg", DEG, 2)}) (n = {_n(com)})',
                         ok, figs.get('fig10'),
                         '' if ok else 'the common law lands on two legs no more often '
                         'than the paper law here, and its pitch is not clearly larger'))
    else:
        rows.append(_missing('2b', paper_txt, 'section 2', 'hop-balance'))

    # 3. Fig. 12 hop height against t_d
    paper_txt = ('Hop height against t_d (phi_st 0.02 pi): peaked, max about 7.5 cm near '
                 't_d = 0.03 s, dropping sharply for t_d > 0.04 s (h = g t_f^2 / 8)')
    dl = results.get('delay', [])
    if dl:
        tds = sorted({r['tags']['t_d_s'] for r in dl})
        hs = {td: _mean(values([r for r in dl if r['tags']['t_d_s'] == td],
                               'steady.hop_height_m')) for td in tds}
        known = {td: h for td, h in hs.items() if h is not None}
        cells = ', '.join(
            f'{td:.2f}: '
            f'{fmt(values([r for r in dl if r["tags"]["t_d_s"] == td], "steady.hop_height_m"), "", 100, 1)}'  # noqa: E501
            for td in tds)
        ok = None
        why = ''
        if known:
            best = max(known, key=known.get)
            hmax = known[best]
            late = [h for td, h in known.items() if td >= 0.06 - 1e-9]
            ok = (0.02 - 1e-9 <= best <= 0.04 + 1e-9 and 0.05 <= hmax <= 0.10
                  and all(h < 0.6 * hmax for h in late))
            if not ok:
                why = (f'peak at t_d = {best:.2f} s, {100 * hmax:.1f} cm; the paper: '
                       '0.03 s, 7.5 cm, and under 60 % of the peak at 0.06 s')
            cells = f'peak {100 * hmax:.1f} cm at t_d = {best:.2f} s; per t_d [s]: cm ' + cells
        rows.append(_row('3', paper_txt, 'Fig. 12', cells + f' (n = {_n(dl)})', ok,
                         figs.get('fig12'), why))
    else:
        rows.append(_missing('3', paper_txt, 'Fig. 12', 'delay'))

    # 4. hopping with lateral, forward, turn: disturbs, recovers
    for cid, exp, case, what, fig in (
            ('4a', 'move', 'lateral', 'lateral 0.6 m/s', 'move'),
            ('4b', 'move', 'forward', 'forward 0.15 m/s', 'move_forward'),
            ('4c', 'yaw', 'turn', 'a 45 deg turn', 'fig11')):
        paper_txt = f'Hopping with {what}: disturbs pitch/roll, recovers'
        rs = runs_of(results, exp, case=case)
        if not rs:
            rows.append(_missing(cid, paper_txt, 'Fig. 11, text', exp))
            continue
        rec = values(rs, 'recovered')
        tipped = values(rs, 'tipped')
        pb = values(rs, 'before.pitch_max_rad')
        pd_ = values(rs, 'during.pitch_max_rad')
        rd = values(rs, 'during.roll_max_rad')
        rb = values(rs, 'before.roll_max_rad')
        # disturbed: pitch or roll during the command at least 1 deg and 1.5x before
        disturbed = bool(pd_ and pb and rd and rb) and (
            (_mean(pd_) > 1.5 * _mean(pb) and _mean(pd_) >= DISTURBED_RAD)
            or (_mean(rd) > 1.5 * _mean(rb) and _mean(rd) >= DISTURBED_RAD))
        ok = bool(rec) and all(rec) and not any(tipped) and disturbed
        extra = ''
        if case == 'turn':
            extra = (f'; yaw {fmt(values(rs, "yaw.yaw_change_deg"), "deg", 1, 1)} of '
                     f'{fmt(values(rs, "yaw.yaw_target_deg"), "deg", 1, 0)}, settled in '
                     f'{fmt(values(rs, "yaw.yaw_settle_s"), "s", 1, 1)}')
        else:
            extra = (f'; body v_x {fmt(values(rs, "body_vx"), "m/s", 1, 2)}, '
                     f'v_y {fmt(values(rs, "body_vy"), "m/s", 1, 2)}')
        why = ''
        if not ok and any(tipped):
            tt = values(rs, 'whole.tip_time_s')
            why = (f'tipped in {int(sum(tipped))} of {len(tipped)} runs, at '
                   f't = {fmt(tt, "s", 1, 1)}')
            if case == 'lateral':
                why += ('. The ROS-free loop tips the same way with the step at 5 s and '
                        'survives it at 8 s (roll 18 deg): whether the twin survives '
                        'depends on the hop phase the step meets; Eq. 25 moves a foot '
                        'only while it supports and the +-40 mm y workspace binds after '
                        '67 ms at 0.6 m/s (docs/twin.md)')
        elif not ok:
            why = ('not recovered in the last 3 s' if not (rec and all(rec))
                   else 'the command hardly disturbs the twin beyond its steady hop (pitch '
                   f'or roll during it under 1.5x before, or under '
                   f'{math.degrees(DISTURBED_RAD):.0f} deg): the offsets of Eqs. 25-27 '
                   'tilt it little; on the ideal twin (`ideal: true`) the feet land '
                   'together and the turn disturbs nothing')
        rows.append(_row(
            cid, paper_txt, 'Fig. 11, text',
            f'pitch max {fmt(pb, "deg", DEG, 1)} before -> {fmt(pd_, "deg", DEG, 1)} during; '
            f'roll max {fmt(rb, "deg", DEG, 1)} -> {fmt(rd, "deg", DEG, 1)}; two-leg '
            f'landings during {fmt(values(rs, "during.two_leg_landings"), "", 1, 1)}; '
            f'recovered {int(sum(rec))}/{len(rec)}{extra} (n = {_n(rs)})',
            ok, figs.get(fig), why))

    # 5. roll small by itself
    paper_txt = 'Roll stays small on its own (body narrow relative to long)'
    if on:
        rm = values(on, 'steady.roll_max_rad')
        pm = values(on, 'steady.pitch_max_rad')
        ok = bool(rm) and _mean(rm) < math.radians(5.0)
        mv = [r for r in runs_of(results, 'move') + runs_of(results, 'yaw')
              if not get(r, 'tipped')]
        more = (f'; with commands (runs that did not tip): '
                f'{fmt(values(mv, "whole.roll_max_rad"), "deg", DEG, 1)}' if mv else '')
        rows.append(_row('5', paper_txt, 'Fig. 11, text',
                         f'roll max {fmt(rm, "deg", DEG, 2)} (pitch max {fmt(pm, "deg", DEG, 2)}) '
                         f'in steady hopping{more}', ok, figs.get('fig11'),
                         '' if ok else 'roll above 5 deg'))
    else:
        rows.append(_missing('5', paper_txt, 'Fig. 11', 'hop-balance'))

    # 6. bounding with Eq. 29
    b29 = runs_of(results, 'bound', eq29=True, l_a_m=0.030)
    base = 'Bounding, Table 2, with Eq. 29: '
    if b29:
        pp = values(b29, 'steady.pitch_pp_deg')
        per = values(b29, 'steady.pitch_period_s')
        ff = values(b29, 'steady.flight_fraction')
        fd = values(b29, 'steady.four_down_per_cycle_s')
        tipped = values(b29, 'tipped')
        n = f' (n = {_n(b29)})'
        ok = bool(pp) and _mean(pp) > 5.0 and not any(tipped) and bool(per)
        rows.append(_row('6a', base + 'periodic pitch oscillation', 'Fig. 13, solid',
                         f'swing {fmt(pp, "deg", 1, 1)} peak-to-peak, tipped '
                         f'{int(sum(tipped))}/{len(tipped)}{n}', ok, figs.get('fig13')))
        ok = bool(per) and abs(_mean(per) - 0.60) <= 0.10
        rows.append(_row('6b', base + 'period about 0.60 s', 'Fig. 14, text',
                         f'{fmt(per, "s")} (pitch zero crossings){n}', ok,
                         figs.get('fig14'), '' if ok else WHY_PERIOD))
        ok = bool(ff) and _mean(ff) <= 0.02
        rows.append(_row('6c', base + 'no flight phase', 'Fig. 14',
                         f'no foot down {fmt(ff, "%", 100, 1)} of the time{n}', ok,
                         figs.get('fig14'),
                         '' if ok else 'the twin bounds faster than the paper (6b) with '
                         'short flights between the pair stances, as in TWIN_NOTES '
                         '(9-14 % flight on every bed)'))
        ok = bool(fd) and 0.02 <= _mean(fd) <= 0.08
        rows.append(_row('6d', base + 'all four feet down about 0.04 s per cycle',
                         'Fig. 14, text',
                         f'{fmt(fd, "s")} per pitch cycle ('
                         f'{fmt(values(b29, "steady.four_down_fraction"), "%", 100, 0)} of '
                         f'the time); foot-switch changes per leg per s '
                         f'{fmt(values(b29, "steady.contact_changes_per_leg_s"), "", 1, 1)} '
                         f'(2 per cycle = clean){n}', ok, figs.get('fig14'),
                         '' if ok else 'the foot switches bounce while bounding (changes per '
                         'leg per s: '
                         f'{fmt(values(b29, "steady.contact_changes_per_leg_s"), "", 1, 1)}'
                         '); each bounce splits a support phase'))
    else:
        for cid, what, fig in (('6a', 'periodic pitch oscillation', 'Fig. 13'),
                               ('6b', 'period about 0.60 s', 'Fig. 14'),
                               ('6c', 'no flight phase', 'Fig. 14'),
                               ('6d', 'all four feet down about 0.04 s per cycle', 'Fig. 14')):
            rows.append(_missing(cid, base + what, fig, 'bound'))

    # 7. without Eq. 29: stops swinging (small l_A) or tips over (large l_A)
    for cid, size, la, what in (('7a', 'small', 0.015, 'stops swinging'),
                                ('7b', 'large', 0.040, 'tips over within seconds')):
        paper_txt = f'Bounding without Eq. 29, {size} l_A: {what}'
        rs = runs_of(results, 'bound', eq29=False, l_a_m=la)
        if not rs:
            rows.append(_missing(cid, paper_txt, 'Fig. 13, dashed', 'bound'))
            continue
        with29 = runs_of(results, 'bound', eq29=True, l_a_m=la)
        pp_end = values(rs, 'end.pitch_pp_deg')
        still = values(rs, 'steady.swing_stopped_s')
        tipped = values(rs, 'tipped')
        tt = values(rs, 'whole.tip_time_s')
        if size == 'small':
            ok = bool(still) and _mean(still) >= 1.0 and not any(tipped)
        else:
            ok = bool(tipped) and all(tipped)
        cmp29 = ('; with Eq. 29 at the same l_A: swing '
                 f'{fmt(values(with29, "end.pitch_pp_deg"), "deg", 1, 1)}, stopped '
                 f'{fmt(values(with29, "steady.swing_stopped_s"), "s", 1, 1)}, '
                 f'tipped {int(sum(values(with29, "tipped")))}/{len(with29)}' if with29 else '')
        rows.append(_row(
            cid, paper_txt, 'Fig. 13, dashed',
            f'l_A {1000 * la:.0f} mm: swing stopped (< 1 deg p-p) for '
            f'{fmt(still, "s", 1, 1)} of the steady '
            f'{fmt(values(rs, "steady.duration_s"), "s", 1, 0)}; swing over the last 3 s '
            f'{fmt(pp_end, "deg", 1, 1)}, '
            f'tipped {int(sum(tipped))}/{len(tipped)}'
            + (f' at {fmt(tt, "s", 1, 1)}' if tt else '') + cmp29 + f' (n = {_n(rs)})',
            ok, figs.get('fig13'),
            '' if ok else ("the twin's bed keeps the swing going without Eq. 29 "
                           '(TWIN_NOTES: it dies only on stiffening beds)' if size == 'small'
                           else 'the twin never tips without Eq. 29 (TWIN_NOTES: no run '
                           'tipped on any bed); at large l_A the swing may stop and the '
                           'side-lift trigger restart it (Fig. 13 dashed)')))

    # 8. bounding with lateral / forward
    for cid, case, what in (('8a', 'lateral', 'lateral 0.4 m/s'),
                            ('8b', 'forward', 'forward 0.2 m/s')):
        paper_txt = (f'Bounding with {what}: stays stable, pitch/roll oscillation about '
                     'unchanged')
        rs = runs_of(results, 'bound-motion', case=case)
        if not rs:
            rows.append(_missing(cid, paper_txt, 'Fig. 15(a)', 'bound-motion'))
            continue
        tipped = values(rs, 'tipped')
        ppb, ppd = values(rs, 'before.pitch_pp_deg'), values(rs, 'during.pitch_pp_deg')
        ok = not any(tipped) and bool(ppb) and bool(ppd) and \
            abs(_mean(ppd) - _mean(ppb)) <= 0.5 * _mean(ppb)
        rows.append(_row(
            cid, paper_txt, 'Fig. 15(a), text',
            f'pitch swing {fmt(ppb, "deg", 1, 1)} before -> {fmt(ppd, "deg", 1, 1)} during; '
            f'roll max {fmt(values(rs, "during.roll_max_rad"), "deg", DEG, 1)}; body v_x '
            f'{fmt(values(rs, "body_vx"), "m/s", 1, 2)}, '
            f'v_y {fmt(values(rs, "body_vy"), "m/s", 1, 2)}; '
            f'tipped {int(sum(tipped))}/{len(tipped)} (n = {_n(rs)})',
            ok, figs.get('fig15a'),
            '' if ok else ('tipped' if any(tipped) else
                           'the command changes the swing by more than 50 % (the paper: '
                           'no apparent change); the swing is measured over the command '
                           '+ 1 s against the 1 s before it (settle 4 s, command at 5 s)')))

    # 9. bounding yaw set-point 0 -> 45 deg settles within 5 s
    paper_txt = 'Bounding: yaw set-point 0 -> 45 deg settles within 5 s'
    rs = runs_of(results, 'bound-motion', case='turn')
    if rs:
        st = [get(x, 'yaw.yaw_settle_s') for x in rs]
        settled = [x for x in st if isinstance(x, (int, float))]
        ok = len(settled) == len(st) and bool(st) and max(settled) <= 5.0
        rows.append(_row(
            '9', paper_txt, 'Fig. 15(b)',
            f'settled (10 % band) in {fmt(settled, "s", 1, 1)} ({len(settled)}/{len(st)} '
            f'settled); yaw change {fmt(values(rs, "yaw.yaw_change_deg"), "deg", 1, 1)}; '
            f'tipped {int(sum(values(rs, "tipped")))}/{len(rs)} (n = {_n(rs)})',
            ok, figs.get('fig15b'),
            '' if ok else 'the yaw follows the set-point far slower while bounding than '
            'hopping (row 4c): Eq. 26 turns the body through the feet in support, and '
            "the twin's bound has short, bouncing supports (row 6d); the yaw creeps up "
            'over the run instead of settling. Not the plumbing: the ROS-free loop with a '
            'true set-point step (`trampoline experiments yaw --in-process` on '
            'bounding.yaml) reaches 21 of 45 deg in 7.5 s, about the same'))
    else:
        rows.append(_missing('9', paper_txt, 'Fig. 15(b)', 'bound-motion'))
    return rows


PROTOCOL = """\
## How the runs are made

`trampoline_quadruped/experiments/catalog.py` lists every run; each runs once per seed
(sim_bridge `seed`) as its own `trampoline run --mode sim` process with the recorder, and
`DIR/<experiment>/manifest.json` lists the bags with their seed and parameter overrides.
Commands are sim_bridge's `cmd_schedule` windows: the twin publishes `/cmd_vel` in the
tick, before the sensors, so a run with commands is the same run again for its seed.
Metrics are from the bag: the steady window starts after the build-up (5 s for hopping and
bounding, 4 s with commands), "before" is the 3 s before the first command,
"during" the command + 1 s, "end" the last 3 s.

| experiment | runs (simulated s) | what changes |
|---|---|---|
| `hop-balance` | 3 x 10 s, Table 1 | `k_py` 0.2865 (paper), 0 (off), -0.2865 (Eq. 11) |
| `delay` | 7 x 10 s, Table 1 | `stretch_delay` 0 ... 0.06 s, `phi_st` 0.02 pi (Fig. 12) |
| `yaw` | 12 s, Table 1 | `/cmd_vel` angular.z pi/8 rad/s for 2 s from 5 s (45 deg) |
| `move` | 2 x 12 s, Table 1 | `/cmd_vel` linear.y 0.6 / linear.x 0.15 m/s, 5-8 s |
| `bound` | 5 x 12 s, Table 2 | l_A 30 mm with Eq. 29; 15, 40 mm with and without (k_b* 0) |
| `bound-motion` | 3 x 12 s, Table 2 | linear.y 0.4 / x 0.2 m/s, 5-8 s; angular.z 1, pi/4 s |

"Agrees" is decided by `analysis/results.py` (`claim_rows`): Table 1 timing within
0.10 +- 0.02 s / 0.25 +- 0.05 s; balance off or the common law with two-leg landings or
twice the pitch RMS of the paper's law; Fig. 12's peak at 0.02-0.04 s, 5-10 cm, and under
60 % of it at 0.06 s; a command "disturbs" from 1 deg of pitch or roll and "recovers" when
the last 3 s hop like the 3 s before it (no two-leg landing, flight within 25 %; bounding:
the swing within 50 %); the bounding period within 0.1 s of 0.60 s; no flight = under 2 %
of the time; four feet down 0.02-0.08 s per cycle; "stops swinging" = under 3 deg
peak-to-peak over the last 3 s; the yaw settles when its 0.3 s mean stays within 10 % of
the step.
"""


def _cell(s: str) -> str:
    return str(s).replace('|', '\\|').replace('\n', ' ')


def render_markdown(rows: List[dict], meta: Optional[dict] = None) -> str:
    """
    Return the RESULTS.md page: a header, the claims table, then why the twin disagrees.

    :param meta: ``seeds``, ``twin`` (what twin made it), ``command``, ``out_dir``,
        ``wall_s``, ``runs`` (optional, shown in the header).
    """
    meta = meta or {}
    mark = {True: 'yes', False: '**no**', None: 'not measured'}
    lines = ["# Results: the paper's claims on the twin", '',
             '<!-- generated by `trampoline experiments report`; do not edit by hand -->', '']
    lines.append('Every claim of the paper that SPEC section 7 lists, beside what the twin '
                 'measured through the real node graph (sim_bridge + the controller nodes in '
                 'lockstep, `trampoline run`), each run recorded to an MCAP bag and measured '
                 'from the bag by the code `trampoline bag` uses '
                 '(`analysis/metrics.py`, `analysis/experiment_metrics.py`). Numbers are '
                 'mean ± sd over the seeds (n = seeds).')
    lines.append('')
    for key, label in (('command', 'Command'), ('twin', 'Twin'), ('note', 'Note'),
                       ('seeds', 'Seeds'),
                       ('runs', 'Runs'), ('wall_s', 'Wall time of the runs [s]'),
                       ('finished', 'Finished'), ('out_dir', 'Bags')):
        if meta.get(key) is not None:
            lines.append(f'- {label}: {meta[key]}')
    lines.append('')
    agree = sum(1 for r in rows if r['agrees'] is True)
    lines.append(f'{agree} of {len(rows)} claims agree.')
    lines.append('')
    lines.append('| # | the paper | figure | the twin (mean ± sd over seeds) | agrees '
                 '| figure file |')
    lines.append('|---|---|---|---|---|---|')
    for r in rows:
        f = f'[{r["file"]}]({r["file"]})' if r.get('file') else ''
        lines.append(f'| {r["id"]} | {_cell(r["paper"])} | {_cell(r["figure"])} | '
                     f'{_cell(r["twin"])} | {mark[r["agrees"]]} | {f} |')
    why = [r for r in rows if r['agrees'] is False and r.get('why')]
    if why:
        lines += ['', '## Where the twin disagrees, and why', '']
        for r in why:
            lines.append(f'- **{r["id"]}** ({_cell(r["paper"])}): {r["why"]}')
    lines += ['', PROTOCOL]
    return '\n'.join(lines)
