"""Grey-box identification: from a logged experiment to a calibrated plant model (docs/identify.md).

::

    rkctl excite   --plant M --kind prbs|multisine|steps|optimal --duration S --out u.csv    excite.py, optimal.py, schedule.py
    rkctl run      --plant M --controller open-loop --input u.csv --case C --out log/         open_loop.py
    rkctl identify --plant M --data log/trajectory.csv --estimate a,b --out id/               data.py → fit.py → uncertainty.py, profile.py,
                                                                                               quality.py → results.py, plots.py
    rkctl codegen  PLANT.py --parameters id/identified.json                                   the calibrated model, for run, export-c, fmu

The fit (:mod:`~rkctl.identify.fit`) is weighted least squares on the measurements,
by multiple shooting over the plant's RK4 step (:mod:`~rkctl.identify.problem`:
the generator's step with the estimated parameters free, exact derivatives,
compiled), with the parameters in their declared bounds, every experiment's
initial state estimated, and several experiments at once. What the data
determine is reported by :mod:`~rkctl.identify.uncertainty` (Gauss-Newton
covariance, correlations, rank) and :mod:`~rkctl.identify.profile`
(profile-likelihood intervals).

The entry points, by module: :func:`rkctl.identify.identify.identify`,
:func:`rkctl.identify.source.resolve_plant`, :func:`rkctl.identify.data.load_experiment`,
:func:`rkctl.identify.fit.fit`, :func:`rkctl.identify.problem.fit_model`,
:func:`rkctl.identify.schedule.make_design`, :mod:`rkctl.identify.excite`,
:func:`rkctl.identify.optimal.optimal`. This face imports none of them, so the
open-loop controller (:mod:`~rkctl.identify.open_loop`) loads without the rest.
"""
