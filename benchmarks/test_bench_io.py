"""Time to refuse a 64 MB junk motion file (issue 21: under 1 s; it was 6-14 s when files were
split into all their lines before the first check).

The junk kinds are the reliability tests' (conftest.py ``junk_bvh``; tests/test_reliability.py
bounds the memory);
the bound is asserted when benchmarks run (``--benchmark-enable``), on the best round.
"""

import pytest

from mcmr.core.errors import BvhError
from mcmr.io.bvh import read_bvh

REFUSE_S_MAX = 1.0


@pytest.mark.parametrize(
    "kind", ["junk lines", "blank lines", "one long line", "junk after the frames"]
)
def test_bench_refuse_64_mb_junk(benchmark, junk_bvh, kind):
    path = junk_bvh(kind)

    def refuse():
        with pytest.raises(BvhError):
            read_bvh(path)

    benchmark.pedantic(refuse, rounds=3, iterations=1, warmup_rounds=0)
    benchmark.extra_info.update(file_bytes=path.stat().st_size)
    if benchmark.enabled:
        assert benchmark.stats.stats.min < REFUSE_S_MAX, benchmark.stats.stats.min
