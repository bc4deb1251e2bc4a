"""CS-25 load-case campaigns on Dask: the campaign file (:mod:`.spec`, read
with :mod:`.values` into the data of :mod:`.schema`), its cases
(:mod:`.matrix`), one case (:mod:`.cases`), the run (:mod:`.run`) and the
envelopes (:mod:`.post`); ``python -m harness campaign`` is
:func:`.run.register`."""

from .run import (
    LOG_NAME,
    THREAD_ENV,
    execute_cases,
    finished_cases,
    fmu_spot_check,
    read_result,
    register,
    run_campaign,
)

__all__ = ["LOG_NAME", "THREAD_ENV", "execute_cases", "finished_cases", "fmu_spot_check",
           "read_result", "register", "run_campaign"]
