"""The machine facts of the benchmarks' results (bench/_common.py) and of a training run's
summary (`omni_ddpg_agent.training.run_log.host`): the processor's identity read from
/proc/cpuinfo's first block, so that the figures of two hosts of one machine kind are told
apart."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / 'bench'))
import _common  # noqa: E402

ZEN5 = """processor\t: 0
vendor_id\t: AuthenticAMD
cpu family\t: 26
model\t\t: 2
model name\t: AMD EPYC
flags\t\t: fpu sse2 avx fma avx2 avx512f avx512bw

processor\t: 1
vendor_id\t: GenuineIntel
cpu family\t: 6
model name\t: not the first block
flags\t\t: sse2
"""

ZEN3 = ZEN5.replace('26', '25').replace('model\t\t: 2', 'model\t\t: 1').replace(
    ' avx512f avx512bw', '')


def test_the_first_processor_block_names_the_cpu_and_its_widest_vectors():
    assert _common.cpu_identity(ZEN5) == {
        'model_name': 'AMD EPYC', 'vendor': 'AuthenticAMD', 'family': '26', 'model': '2',
        'widest_vector': 'avx512f'}
    older = _common.cpu_identity(ZEN3)
    assert (older['family'], older['model'], older['widest_vector']) == ('25', '1', 'avx2')


def test_no_cpuinfo_is_no_identity_and_this_machine_reports_its_own():
    assert _common.cpu_identity('') is None
    here = _common.machine()['cpu']
    if Path('/proc/cpuinfo').exists():
        assert here['vendor'] and here['widest_vector'] is not None
    else:
        assert here is None


def test_the_results_table_names_the_host_where_the_record_does():
    import run_all
    assert run_all.host_label({'machine': {'cpu': _common.cpu_identity(ZEN5)}}) == \
        'family-26 host'
    assert run_all.host_label({'machine': {'platform': 'Linux'}}) == ''  # older records
    assert run_all.host_label({}) == ''
