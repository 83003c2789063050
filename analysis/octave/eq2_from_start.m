## Octave's lsqcurvefit started from given parameters, one run per branch: does the reference
## solver find a lower sum of squares than the fit it is started from?
## (analysis/tests/octave_crosscheck.rs: where a branch's minimum is not unique, e.g. a step fit
## with nu at 0, our own minimum is checked by Octave's solver rather than against Octave's
## path from the paper's start.)
##
## octave-cli -q --no-gui --norc eq2_from_start.m IN.csv STARTS.csv OUT.csv
##
## IN.csv rows:     branch_id,phi_deg,torque_nm
## STARTS.csv rows: branch_id,C,phi_TP,nu,k_TP,M_TP,second_run (1: the widened bounds, else
##                  the first run's)
## OUT.csv rows:    branch_id,C,phi_TP,nu,k_TP,M_TP,sum_sq,exitflag

1;
pkg load optim
addpath (fileparts (mfilename ("fullpath")));  # eq2_bounds.m

args = argv ();
data = dlmread (args{1}, ",");
starts = dlmread (args{2}, ",");
model = @(p, x) p(1) .* sign (x - p(2)) .* abs (x - p(2)) .^ p(3) + p(4) .* (x - p(2)) + p(5);
opts = optimset ("TolFun", 1e-10, "TolX", 1e-10, "MaxIter", 2000);
out = zeros (rows (starts), 8);
for k = 1:rows (starts)
  id = starts(k, 1);
  r = data(:, 1) == id;
  phi = data(r, 2);
  m = data(r, 3);
  [~, lb, ub, lb2, ub2] = eq2_bounds (phi, m);
  if starts(k, 7) > 0
    lb = lb2;
    ub = ub2;
  endif
  x0 = min (max (starts(k, 2:6), lb), ub);
  [p, ~, ~, flag] = lsqcurvefit (model, x0, phi, m, lb, ub, opts);
  p = p(:)';
  out(k, :) = [id, p, sum((model (p, phi) - m) .^ 2), flag];
endfor
fid = fopen (args{3}, "w");
fprintf (fid, "%d,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%d\n", out');
fclose (fid);
