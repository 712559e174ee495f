"""Run every benchmark and regenerate the benchmark table in docs/benchmarks.md.

    python bench/run_all.py            # full runs, results in bench/results/*.json
    python bench/run_all.py --table    # only rebuild the table from the results
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
TABLE_DOC = HERE.parent / 'docs' / 'benchmarks.md'
BENCHMARKS = ('sim_throughput', 'ros_loop', 'fixed_rate', 'recorder_rate', 'update_throughput',
              'update_flops', 'denormals', 'memory', 'inference_latency', 'time_to_track',
              'defaults_sweep', 'ros_fleet', 'sweep_overhead', 'seed_group')
BEGIN, END = '<!-- bench:begin -->', '<!-- bench:end -->'


def load(name: str) -> dict | None:
    path = HERE / 'results' / f'{name}.json'
    return json.loads(path.read_text()) if path.exists() else None


def fmt(v: float) -> str:
    return f'{v:,.0f}' if v >= 100 else f'{v:.3g}'


def wall_cell(v: dict, budget: float) -> str:
    """A censored median wall time ('>=' when seeds missed within the budget)."""
    return (f"{'>= ' if v['median_wall_s'] >= budget else ''}"
            f"{v['median_wall_s']:.0f} s ({v['reached']} seeds)")


def host_label(result: dict) -> str:
    """The processor a result was measured on, where its record names one (``machine.cpu``,
    recorded since hosts of one machine kind were seen to differ): 'family-26 host'."""
    cpu = result.get('machine', {}).get('cpu')
    return f"family-{cpu['family']} host" if cpu and cpu.get('family') else ''


def table() -> str:
    rows = ['| benchmark | figure | ours (median) | baseline (median) | ratio | target |',
            '|---|---|---|---|---|---|']
    st = load('sim_throughput')
    if st:
        for key, f in st['figures'].items():
            if key == 'mujoco_real_time_factor':
                rows.append(f"| MuJoCo plant, one robot | x real time | {fmt(f['median'])} "
                            f"| 1 (real time) | {f['median']:.0f}x | >= 1x |")
                continue
            s = f['robot_steps_per_s']
            rows.append(f"| simulator, {key} | robot-steps/s, voltage drive | "
                        f"{fmt(s['voltage']['median'])} | {fmt(s['plain_numpy']['median'])} "
                        f"(plain numpy RK4) | {f['ratio_voltage_to_plain']:.1f}x | >= 1x |")
            rows.append(f"| simulator, {key} | robot-steps/s, velocity drive | "
                        f"{fmt(s['velocity']['median'])} | same | "
                        f"{f['ratio_velocity_to_plain']:.1f}x | "
                        f"{'>= 20,000 steps/s' if key == 'N=1' else ''} |")
    rl = load('ros_loop')
    if rl:
        names = {'single_threaded': 'one process, SingleThreadedExecutor',
                 'events': 'one process, EventsExecutor', 'two_processes': 'two processes'}
        for key, f in rl['figures'].items():
            rows.append(f"| lockstep over topics, {names[key]} | steps/s | "
                        f"{fmt(f['sim_steps_per_s']['median'])} | "
                        f"{fmt(f['echo_round_trips_per_s']['median'])} (bare rclpy echo) | "
                        f"{100 * f['ratio_to_echo']:.0f} % | "
                        f"{'>= 70 %' if key == 'events' else ''} |")
    fr = load('fixed_rate')
    if fr:
        j = fr['jitter_ms']
        rows.append(f"| fixed rate 50 Hz, {fr['seconds']:.0f} s | period jitter p50 / p99 / max "
                    f"| {j['p50']:.3f} / {j['p99']:.3f} / {j['max']:.3f} ms | | | |")
        rows.append(f"| fixed rate 50 Hz, {fr['seconds']:.0f} s | missed ticks | "
                    f"{fr['missed_ticks']} of {fr['expected_messages']} | | | |")
    rr = load('recorder_rate')
    if rr:
        best = rr['max_lossless_rate_hz']
        rows.append(f"| recorder_node, /odom from another process | highest lossless rate "
                    f"(of {', '.join(str(r) for r in sorted({x['rate_hz'] for x in rr['runs']}))}"
                    f" msg/s) | {best['recorder']:,} msg/s | {best['bare_subscriber']:,} msg/s "
                    f"(bare raw subscriber) | {100 * (rr['ratio_to_bare'] or 0):.0f} % | "
                    f">= {rr['system_rate_hz']} msg/s (the system's rate) |")
    ut = load('update_throughput')
    if ut:
        for key, f in ut['figures'].items():
            sb3 = f.get('sb3', {}).get('median')
            rows.append(f"| update throughput, {key.replace('_', ' ')}, batch 128 | updates/s | "
                        f"{fmt(f['ours']['median'])} | {fmt(sb3) if sb3 else '-'} (SB3), "
                        f"{fmt(f['plain_torch']['median'])} (plain PyTorch) | "
                        f"{f.get('ratio_to_sb3', float('nan')):.2f}x SB3 | "
                        f"{'>= 2x SB3' if key == 'ddpg_128x128' else ''} |")
    uf = load('update_flops')
    if uf:
        for key, f in uf['figures'].items():
            if 'seeds' in f:  # the batched learner: its rate in all, against the lone one
                rows.append(f"| update FLOP rate, {f['seeds']} seeds batched, "
                            f"{key.split('_')[0]} 128x128, batch 128 | GFLOP/s, all seeds "
                            f"({f['seed_updates_per_s']:.0f} seed-updates/s) | "
                            f"{f['achieved_gflop_per_s_all_seeds']:.1f} | "
                            f"{uf['peak_gflop_per_s']:.0f} (peak), "
                            f"{100 * f['lone_fraction_of_peak_same_repeats']:.0f} % lone in "
                            f"the same repeats | "
                            f"{100 * f['fraction_of_peak_all_seeds']:.1f} % of peak, "
                            f"{f['seed_updates_vs_lone']:.2f}x lone per seed | >= 40 % |")
                continue
            rows.append(f"| update FLOP rate, {key.replace('_', ' ')}, batch 128 | GFLOP/s "
                        f"({f['flops_per_update'] / 1e6:.0f} MFLOP per update) | "
                        f"{f['achieved_gflop_per_s']:.1f} | {uf['peak_gflop_per_s']:.0f} "
                        f"(one-core FP32 matmul peak), {f['mm_at_update_shape_gflop_per_s']:.0f} "
                        f"(matmul at the update's shapes) | "
                        f"{100 * f['fraction_of_peak']:.1f} % of peak | "
                        f"{'>= 40 %' if key in ('ddpg_128x128', 'shipped_128x128') else ''} |")
    sg = load('seed_group')
    if sg:
        w = sg['wall_s']
        rows.append(f"| three seeds of the general recipe, {sg['steps_per_seed']:,} steps "
                    f"each | s of wall time | {w['batched_1_thread']:.0f} (--seeds, one "
                    f"process) | {w['side_by_side_processes']:.0f} (a process per seed) | "
                    f"{sg['speedup_vs_side_by_side']['batched_1_thread']:.2f}x | |")
    dn = load('denormals')
    if dn:
        f = dn['figures']
        rows.append(f"| paper preset after {dn['training_steps']:,} steps, "
                    f"{100 * dn['subnormal_share_of_weights']:.0f} % of weights subnormal | "
                    f"updates/s | {fmt(f['flush_on']['median'])} (flushed to zero, omni-train's "
                    f"default) | {fmt(f['flush_off']['median'])} (not flushed) | "
                    f"{dn['ratio_on_to_off']:.1f}x |  |")
    me = load('memory')
    if me:
        rows.append(f"| replay memory, {me['transitions']:,} transitions | resident bytes per "
                    f"transition | {me['resident_bytes_per_transition']:.1f} | "
                    f"{me['raw_float32_bytes_per_transition']} (raw float32) | "
                    f"{me['ratio_to_raw']:.2f}x | <= 1.2x |")
    fl = load('ros_fleet')
    if fl:
        base = fl['figures']['random_actions'][0]
        for f in fl['figures']['random_actions'][1:]:
            rows.append(f"| one trainer, {f['robots']} lockstep simulators in separate processes "
                        f"(random actions) | steps/s | {fmt(f['steps_per_s'])} | "
                        f"{fmt(base['steps_per_s'])} (1 simulator) | "
                        f"{f['steps_per_s'] / base['steps_per_s']:.2f}x | |")
    il = load('inference_latency')
    if il:
        a, p = il['actor'], il['pid_baseline']
        rows.append(f"| agent_node at 50 Hz, odometry in -> command out | p50 / p99 latency | "
                    f"{a['p50_us']:.0f} / {a['p99_us']:.0f} us (actor) | {p['p50_us']:.0f} / "
                    f"{p['p99_us']:.0f} us (PID) | | |")
        if 'onnx_actor' in il:
            o = il['onnx_actor']
            rows.append(f"| agent_node at 50 Hz, ONNX actor (onnxruntime, no torch) | p50 / "
                        f"p99 latency | {o['p50_us']:.0f} / {o['p99_us']:.0f} us | "
                        f"{a['p50_us']:.0f} / {a['p99_us']:.0f} us (torch actor) | | |")
        if 'forward' in il:
            f, t = il['forward']['onnxruntime'], il['forward']['torch']
            rows.append(f"| actor forward pass, one observation | p50 / p99 | "
                        f"{f['p50_us']:.1f} / {f['p99_us']:.1f} us (onnxruntime) | "
                        f"{t['p50_us']:.1f} / {t['p99_us']:.1f} us (torch) | "
                        f"{il['forward']['torch_to_onnxruntime_p50']:.1f}x "
                        '(torch / onnxruntime) | |')
        if 'forward_general' in il:
            g, f = il['forward_general']['onnxruntime'], il['forward']['onnxruntime']
            width = ' x '.join(str(h) for h in il['forward_general']['hidden'])
            rows.append(f"| the general tracker's ensemble (three actors, {width}), forward pass, "
                        f"one observation | p50 / p99 | {g['p50_us']:.1f} / {g['p99_us']:.1f} us "
                        f"(onnxruntime) | {f['p50_us']:.1f} / {f['p99_us']:.1f} us (one actor) | "
                        f"{g['p50_us'] / f['p50_us']:.1f}x | |")
    variants = sorted(p.stem for p in (HERE / 'results').glob('time_to_track.*.json')
                      if not p.stem.endswith('.quick'))
    for tt in filter(None, map(load, ['time_to_track', *variants])):
        if set(tt['runs']) != {'ours', 'sb3_ddpg', 'sb3_td3'}:
            continue  # a pilot of some learners (--learners): its figures are in the prose
        changed = ''.join(f', both with {k}={v}' for k, v in tt.get('overrides', {}).items())
        changed += ''.join(f', ours with {k}={v}'
                           for k, v in tt.get('ours_overrides', {}).items())
        if tt.get('sb3_settings', 'ours') != 'ours':
            changed += ", SB3 with rl-baselines3-zoo's settings"
        host = host_label(tt)
        changed += f', {host}' if host else ''
        goal = f">= {tt.get('target', {}).get('speedup_min', 5.0):g}x"
        at = tt.get('target', {}).get('at')  # the one threshold the target is set at
        budget = tt['budget_s']
        for thr, f in tt['figures'].items():
            sp = f.get('speedup_vs_faster_peer')
            sp_txt = '-' if sp is None else (f"{'>= ' if f.get('speedup_is_lower_bound') else ''}"
                                              f'{sp:.1f}x')
            where = 'random references, suite median' if tt.get('task') == 'random' \
                else 'circle'
            rows.append(f"| time to track{changed}, {where} {thr}, {len(tt['seeds'])} seeds | "
                        f"median training wall time | {wall_cell(f['ours'], budget)} | "
                        f"{wall_cell(f['sb3_ddpg'], budget)} (SB3 DDPG), "
                        f"{wall_cell(f['sb3_td3'], budget)} (SB3 TD3) | {sp_txt} | "
                        f"{goal if at in (None, thr) else ''} |")
    ds = load('defaults_sweep')
    if ds:
        base_name, *others = ds['figures']
        seeds = f"seeds {ds['seeds'][0]}-{ds['seeds'][-1]}"
        for thr, base in ds['figures'][base_name].items():
            for name in others:
                other = ds['figures'][name][thr]
                rows.append(f"| omni-train defaults against {name}, circle {thr}, {seeds} | "
                            f"median training wall time | {wall_cell(base, ds['budget_s'])} | "
                            f"{wall_cell(other, ds['budget_s'])} | "
                            f"{other['median_wall_s'] / base['median_wall_s']:.1f}x | |")
    so = load('sweep_overhead')
    if so:
        f = so['figures']
        train = sum(f['training_s_sequential']) / len(f['training_s_sequential'])
        rows.append(f"| omni-sweep, {so['trials']} trials of {train:.0f} s training, local Ray "
                    f"of {so['cpus']} CPUs | wall time | {f['sweep_s']:.0f} s "
                    f"(Ray: {f['overhead_per_trial_s']:.1f} CPU-s per trial) | "
                    f"{f['sequential_s']:.0f} s (omni-train one after another) | "
                    f"{f['speedup']:.2f}x | |")
    return '\n'.join(rows)


def update_readme() -> None:
    text = TABLE_DOC.read_text()
    if BEGIN not in text or END not in text:
        raise SystemExit(f'{TABLE_DOC} has no {BEGIN} ... {END} block')
    new = re.sub(re.escape(BEGIN) + '.*?' + re.escape(END),
                 lambda _: f'{BEGIN}\n{table()}\n{END}', text, flags=re.S)
    TABLE_DOC.write_text(new)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--table', action='store_true',
                    help='only rebuild the table in docs/benchmarks.md')
    args = ap.parse_args()
    if not args.table:
        for name in BENCHMARKS:
            print(f'== {name}', flush=True)
            subprocess.run([sys.executable, str(HERE / f'{name}.py')], check=True,
                           stdout=subprocess.DEVNULL)
    update_readme()
    print(table())


if __name__ == '__main__':
    main()
