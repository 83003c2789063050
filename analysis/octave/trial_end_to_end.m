## A whole cyclic trial as tbm analyze does it, in GNU Octave: the reference of the end-to-end
## cross-check (analysis/tests/octave_crosscheck.rs, a_trial_end_to_end_matches_octave).
##
## octave-cli -q --no-gui --norc trial_end_to_end.m IN.csv FITS.csv SMOOTH.csv
##
## IN.csv rows:     cycle,phase,phi_deg,torque_nm  (phase 1 flexion, 2 extension, 0 anything else)
## FITS.csv rows:   branch_id,first_row,C,phi_TP,nu,k_TP,M_TP,sum_sq,exitflag,second_run
##                  and one last row -1,seconds,0,... : the time of the whole pass below
##                  (tic/toc: start-up and reading excluded)
## SMOOTH.csv rows: row,phi_smoothed,torque_smoothed for every row of a branch
##
## Per branch (a maximal run of rows with one cycle and phase 1 or 2): sgolayfilt (signal
## package) of first order, 51 samples for the angle and 21 for the torque (sect. 2.3.3), on the
## branch alone; then fit_eq2 (sect. 2.4.1, the paper's single start).

1;
pkg load optim
pkg load signal
addpath (fileparts (mfilename ("fullpath")));  # fit_eq2.m

args = argv ();
data = dlmread (args{1}, ",");
cycle = data(:, 1);
phase = data(:, 2);
phi = data(:, 3);
m = data(:, 4);
n = rows (data);

tic;
starts = [];
stops = [];
i = 1;
while i <= n
  if phase(i) == 0
    i++;
    continue;
  endif
  j = i;
  while j < n && phase(j + 1) == phase(i) && cycle(j + 1) == cycle(i)
    j++;
  endwhile
  starts(end + 1) = i;
  stops(end + 1) = j;
  i = j + 1;
endwhile
fits = zeros (numel (starts), 10);
smooth = zeros (0, 3);
for k = 1:numel (starts)
  r = starts(k):stops(k);
  phi_s = sgolayfilt (phi(r), 1, 51);
  m_s = sgolayfilt (m(r), 1, 21);
  [p, ssr, flag, second] = fit_eq2 (phi_s, m_s);
  fits(k, :) = [k - 1, starts(k) - 1, p(:)', ssr, flag, second];
  smooth = [smooth; (r(:) - 1), phi_s(:), m_s(:)];
endfor
seconds = toc;

fid = fopen (args{2}, "w");
fprintf (fid, "%d,%d,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%d,%d\n", fits');
fprintf (fid, "-1,%.17g,0,0,0,0,0,0,0,0\n", seconds);
fclose (fid);
fid = fopen (args{3}, "w");
fprintf (fid, "%d,%.17g,%.17g\n", smooth');
fclose (fid);
