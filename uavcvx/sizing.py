"""A size guard: the memory a solve will need, estimated before anything is built.

The estimate is linear in the number of links M K N (every block's arrays and programs are), in
the UAV pairs per slot (the collision rows), and, for the non-convex NLP, in M times the links
(each link's interference term involves every UAV). Its constants are measured peaks (resident
set of a process running ``solve(..., max_iter=1)``, 2 cores) with a margin of about two:

=========================  ===========  =================  ===============
case                       links        peak over import   per link
=========================  ===========  =================  ===============
sca, M 1, K 3, N 4000      12 000       47 MB              3.9 kB
sca, M 3, K 10, N 400      12 000       45 MB              3.7 kB
sca, M 3, K 6, N 4000      72 000       333 MB             4.6 kB
sca, M 5, K 20, N 400      40 000       98 MB              2.5 kB
nonconvex, M 3, K 10, N 400 12 000      362 MB             30 kB (10 kB x M)
nonconvex, M 3, K 6, N 2000 36 000      996 MB             28 kB (9 kB x M)
=========================  ===========  =================  ===============
"""
from __future__ import annotations

import os

from .errors import OptionsError

__all__ = ["estimate_memory", "available_memory", "check_size"]

#: Bytes: the interpreter with the package and its solvers imported.
BASE = 150e6
#: Bytes per link (M K N) for the sca blocks (Clarabel / OSQP programs, rates, schedule LP).
PER_LINK = 8e3
#: Bytes per UAV pair and slot (collision rows).
PER_PAIR_SLOT = 2e3
#: Bytes per link and UAV for the CasADi/IPOPT model of a non-convex block.
PER_LINK_UAV_NLP = 12e3


def estimate_memory(scenario, method="sca", starts=1):
    """Estimated peak memory [bytes] of ``solve(scenario, method)`` with ``starts`` starts held
    at once (a raced portfolio holds one model per member for the non-convex blocks)."""
    m, k, n = scenario.n_uavs, scenario.n_users, scenario.n_slots
    links = float(m) * k * n
    est = BASE + PER_LINK * links + PER_PAIR_SLOT * (m * (m - 1) / 2) * n
    if method in ("nonconvex", "hybrid"):
        est += PER_LINK_UAV_NLP * links * m * (starts if method == "nonconvex" else 1)
    return est


def available_memory():
    """Memory available to this process [bytes]: ``MemAvailable`` of /proc/meminfo, else the
    physical memory, else None when neither can be read."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024.0
    except OSError:
        pass
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return None


def check_size(scenario, method="sca", starts=1, memory_limit=None):
    """Raise OptionsError, naming the size, if the estimated memory exceeds ``memory_limit``
    [GB] (default: the memory available now)."""
    if memory_limit is not None:
        if isinstance(memory_limit, bool) or not isinstance(memory_limit, (int, float)) or not memory_limit > 0:
            raise OptionsError(f"memory_limit: expected a positive number of GB or None, got {memory_limit!r}")
        limit, what = float(memory_limit) * 1e9, f"memory_limit={memory_limit:g} GB"
    else:
        limit = available_memory()
        if limit is None:
            return
        what = f"the {limit / 1e9:.1f} GB of memory available"
    est = estimate_memory(scenario, method, starts)
    if est > limit:
        m, k, n = scenario.n_uavs, scenario.n_users, scenario.n_slots
        raise OptionsError(f"scenario too large for {method}: M = {m}, K = {k}, N = {n} "
                           f"({m * k * n:,} links) needs about {est / 1e9:.1f} GB, more than {what}; "
                           "use fewer slots (a longer delta_t) or set memory_limit")
