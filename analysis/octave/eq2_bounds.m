## The start and the bounds of the eq. (2) fit of one branch, sect. 2.4.1: shared by fit_eq2.m
## and eq2_from_start.m.
##
## [x0, lb, ub, lb2, ub2] = eq2_bounds (phi, m)
##   x0: the initial guess [A0, -B0/A0, 1, A0, 0] from the regression M = A0 phi + B0, projected
##   onto the first-run bounds lb, ub; lb2, ub2: the widened bounds of the second run.
function [x0, lb, ub, lb2, ub2] = eq2_bounds (phi, m)
  n = numel (phi);
  ab = [phi, ones(n, 1)] \ m;
  a0 = ab(1);
  phi0 = -ab(2) / a0;
  dphi = max (phi) - min (phi);
  dm = max (m) - min (m);
  lb = [0.001, min(phi) - dphi, 0, 0, min(m) - 4 * dm];
  ub = [10 * a0, min(phi) + dphi, 10, 10 * a0, min(m) + 4 * dm];
  x0 = min (max ([a0, phi0, 1, a0, 0], lb), ub);
  lb2 = [0.0001, lb(2) - 0.5 * dphi, 1e-12, 1e-12, lb(5) - 0.5 * dm];
  ub2 = [10 * ub(1), ub(2) + 0.5 * dphi, 2 * ub(3), 10 * ub(4), ub(5) + 0.5 * dm];
endfunction
