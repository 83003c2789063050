## The eq. (2) fit of one branch by sect. 2.4.1 with lsqcurvefit (optim package): shared by
## eq2_lsqcurvefit.m (the branch cross-check) and trial_end_to_end.m (a whole trial).
##
## [p, ssr, flag, second, iters] = fit_eq2 (phi, m)
##   p: [C, phi_TP, nu, k_TP, M_TP]; ssr: summed squared residual; flag: lsqcurvefit's exit flag;
##   second: 1 when a bound was touched and the widened second run made; iters: both runs.
function [p, ssr, flag, second, iters] = fit_eq2 (phi, m)
  model = @(p, x) p(1) .* sign (x - p(2)) .* abs (x - p(2)) .^ p(3) + p(4) .* (x - p(2)) + p(5);
  [x0, lb, ub, lb2, ub2] = eq2_bounds (phi, m);
  opts = optimset ("TolFun", 1e-10, "TolX", 1e-10, "MaxIter", 2000);
  [p, ~, ~, flag, out] = lsqcurvefit (model, x0, phi, m, lb, ub, opts);
  p = p(:)';  # a row, like the bounds (element-wise comparisons below)
  iters = out.iterations;
  w = ub - lb;
  touched = any (abs (p - lb) ./ w < 1e-3 | abs (ub - p) ./ w < 1e-3);
  second = 0;
  if touched
    second = 1;
    [p, ~, ~, flag, out] = lsqcurvefit (model, min (max (p, lb2), ub2), phi, m, lb2, ub2, opts);
    p = p(:)';
    iters = iters + out.iterations;
  endif
  ssr = sum ((model (p, phi) - m) .^ 2);
endfunction
