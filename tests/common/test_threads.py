"""A TLI process runs its BLAS on one thread unless the user set a thread count."""

import json
import os
import subprocess
import sys

import pytest

PROBE = """
import json
from threadpoolctl import threadpool_info
from tli_common.threads import limit_blas_threads
limited = limit_blas_threads()
import numpy, scipy.linalg  # loaded either way, as in a node
print(json.dumps([limited, [(i["internal_api"], i["num_threads"]) for i in threadpool_info()
                            if i["user_api"] == "blas"]]))
"""


def _probe(**env):
    clean = {k: v for k, v in os.environ.items()
             if k not in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS')}
    out = subprocess.run([sys.executable, '-c', PROBE], env={**clean, **env}, check=True,
                         capture_output=True, text=True, timeout=60).stdout
    return json.loads(out.strip().splitlines()[-1])


def test_every_loaded_blas_gets_one_thread():
    limited, libraries = _probe()
    assert limited
    assert len(libraries) >= 2          # numpy's OpenBLAS and scipy's own
    assert all(threads == 1 for _, threads in libraries), libraries


@pytest.mark.parametrize('name', ['OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS'])
def test_a_thread_count_the_user_set_is_kept(name):
    limited, libraries = _probe(**{name: '2'})
    assert not limited
    assert libraries and all(threads == 2 for _, threads in libraries), libraries
