"""Co-simulation master, monolithic reference, evaluation and command line of mbej-cosim.

Layers, data flowing one way:

    cli  ->  job (run_job, study_job, fit_job)  ->  scenario  ->  engine (cosim | monolithic)
         ->  execution (the time loop, its observers; algorithms, contract, simulator | inprocess)
         ->  recorder.History  ->  impact, summary  ->  report, outputs

``job.run_job(scenario, engine, out) -> RunResult`` is the main job: the crossing and its
references through either engine, the summary, the files.  ``study`` and ``ssp`` are packages of
plain functions over the same objects; only ``cli`` knows argparse and only it builds FMUs
(``fmu_build``): the engines take FMU files and know them by their model descriptions.
"""
