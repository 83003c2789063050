## The eq. (2) fit of sect. 2.4.1 with GNU Octave's lsqcurvefit (optim package), the paper's own
## tool: the cross-check of protocols::analysis::fit (analysis/tests/octave_crosscheck.rs).
##
## octave-cli -q --no-gui --norc eq2_lsqcurvefit.m IN.csv OUT.csv TIMING_ID TIMING_REPS
##
## IN.csv rows:  branch_id,phi_deg,torque_nm   (a branch is all rows with one id)
## OUT.csv rows: branch_id,C,phi_TP,nu,k_TP,M_TP,sum_sq,exitflag,second_run,iterations
## and one last row: -1,seconds_per_fit,0,0,0,0,0,0,0,0 for branch TIMING_ID fitted TIMING_REPS
## times (tic/toc inside Octave: start-up excluded).
##
## Procedure (sect. 2.4.1): A0, B0 from the regression M = A0 phi + B0 (operator \); initial
## guess [A0, -B0/A0, 1, A0, 0] (projected onto the bounds); first-run bounds; TolFun = TolX =
## 1e-10; when a parameter lies within 0.001 of the bound interval from a bound, a second run with
## the widened bounds, started from the first run's solution (the paper does not say where it
## starts; protocols::analysis::fit does the same).

1;
pkg load optim
addpath (fileparts (mfilename ("fullpath")));  # fit_eq2.m

args = argv ();
data = dlmread (args{1}, ",");
timing_id = str2double (args{3});
reps = str2double (args{4});
ids = unique (data(:, 1))';
out = zeros (numel (ids) + 1, 10);
for k = 1:numel (ids)
  rows = data(:, 1) == ids(k);
  [p, ssr, flag, second, iters] = fit_eq2 (data(rows, 2), data(rows, 3));
  out(k, :) = [ids(k), p(:)', ssr, flag, second, iters];
endfor
rows = data(:, 1) == timing_id;
phi = data(rows, 2);
m = data(rows, 3);
tic;
for r = 1:reps
  fit_eq2 (phi, m);
endfor
out(end, :) = [-1, toc / reps, zeros(1, 8)];
fid = fopen (args{2}, "w");
fprintf (fid, "%d,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%d,%d,%d\n", out');
fclose (fid);
