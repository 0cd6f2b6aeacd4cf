"""What a command may cost, checked before it starts: the simulated steps, the memory they hold
and the recording they write, from the cost of a step measured on this project's runs.

One guard for ``run``, ``sweep``, ``compare``, ``tradeoff`` and ``map``: a mistyped timestep or
grid is refused in one line naming its size and the flag that runs it anyway, instead of
taking hours or filling the memory.
"""

from __future__ import annotations

#: Peak memory a simulated step of one machine holds until its run is scored or written: the
#: logged circuit states and pose, the derived signals, the recording's encoding. Measured:
#: ``skidsteer run`` of a 3 s and a 30 s hold at 1e-4 s (3e4 and 3e5 steps) peaked at 291 MB
#: and 639 MB of resident memory: 1.29 kB a step beyond the 0.29 GB the program itself takes.
STEP_MEMORY_BYTES = 1300.0
#: Measured: lower-fast, 3 s at 1 ms, 499 kB; the 30 s hold at 1e-4 s, 33.7 MB (112 B a step).
RECORDING_BYTES_PER_STEP = 170.0
#: Wall time of a machine's step inside a batch on this 2-core class of machine, about 20 us
#: (a 64-machine lower-fast batch: 3,000 steps each in about 4 s); a single run's is about 90 us.
STEP_SECONDS = 20e-6

MAX_RUN_STEPS = 10_000_000  # one run: some 15 minutes of stepping
MAX_MEMORY_BYTES = 4e9  # of 24 GB: room for the rest of the machine and a second command
MAX_RECORDING_BYTES = 2e9
MAX_TOTAL_STEPS = 2e8  # all the runs of one command: about an hour of batched stepping


class BudgetError(ValueError):
    """A command that would take hours or fill the memory or the disk."""


def check_budget(
    what: str,
    steps_per_run: float,
    runs: int = 1,
    at_once: int = 1,
    recorded: int = 0,
    allow_large: bool = False,
) -> None:
    """Refuse ``runs`` runs of ``steps_per_run`` steps each, ``at_once`` of them in memory
    together and ``recorded`` of them written, when beyond the limits above (unless
    ``allow_large``): a :class:`BudgetError` naming the figures and ``--allow-large``."""
    if allow_large:
        return
    memory = steps_per_run * at_once * STEP_MEMORY_BYTES
    disk = steps_per_run * recorded * RECORDING_BYTES_PER_STEP
    total = steps_per_run * runs
    over = []
    if steps_per_run > MAX_RUN_STEPS:
        over.append(f"{steps_per_run:.3g} steps a run (limit {MAX_RUN_STEPS:.0e})")
    if memory > MAX_MEMORY_BYTES:
        over.append(
            f"about {memory / 1e9:.3g} GB of memory for {at_once} "
            f"run{'s' if at_once != 1 else ''} at once "
            f"(limit {MAX_MEMORY_BYTES / 1e9:g} GB)"
        )
    if disk > MAX_RECORDING_BYTES:
        over.append(
            f"about {disk / 1e9:.3g} GB of recording (limit {MAX_RECORDING_BYTES / 1e9:g} GB)"
        )
    if total > MAX_TOTAL_STEPS:
        hours = total * STEP_SECONDS / 3600
        over.append(
            f"{runs} runs, {total:.3g} steps in all, some {hours:.2g} h "
            f"(limit {MAX_TOTAL_STEPS:.0e} steps)"
        )
    if over:
        raise BudgetError(f"{what}: " + "; ".join(over) + "; --allow-large runs it")
