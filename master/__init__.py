"""Co-simulation master, monolithic reference, evaluation and command line of mbej-cosim.

Packages along a run's flow, each importing only its own floor and those below
(``tests/test_layers.py``):

    cli  ->  fit, study, ssp  ->  run (plan, fmus, job)  ->  evaluation (impact, fatigue, summary,
    report, outputs)  ->  engines (cosim, monolithic and its C loop, static reference)  ->  coupling
    (execution: the time loop; algorithms, observers, history, contract, simulators)  ->  inputs
    (scenario, checks, files), process (signals, temporary folders, side processes)

``run.job.run_job(scenario, engine, out) -> RunResult`` is the main job: the crossing and its
references through either engine, the summary, the files.  Only the engines run the physics; the
FMU files are built on demand by ``run.fmus`` (``fmu_build``), and the engines know them by their
model descriptions.
"""
