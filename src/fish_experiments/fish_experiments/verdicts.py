"""The sentences of docs/results.md that judge a result, decided from the numbers: a rerun that
changes the numbers changes the wording with them. Plain Python on lists of floats (no ROS, no numpy)."""

import statistics


def met(ok):
    """A target's verdict."""
    return 'met' if ok else 'missed'


def compare(candidate, baseline):
    """How errors `candidate` compare with `baseline` (lower is better), start by start: 'better' when
    the mean and the median are lower and it is lower on at least 3 starts in 4, 'worse' the same the
    other way round, else 'not clearly better'."""
    if not candidate or len(candidate) != len(baseline):
        raise ValueError('compare needs two lists of the same, non-zero length')
    n = len(candidate)
    lower = sum(c < b for c, b in zip(candidate, baseline))
    higher = sum(c > b for c, b in zip(candidate, baseline))
    mean_c, mean_b = statistics.fmean(candidate), statistics.fmean(baseline)
    med_c, med_b = statistics.median(candidate), statistics.median(baseline)
    if mean_c < mean_b and med_c < med_b and lower >= 0.75 * n:
        return 'better'
    if mean_c > mean_b and med_c > med_b and higher >= 0.75 * n:
        return 'worse'
    return 'not clearly better'


def count_lower(candidate, baseline):
    """(starts where candidate < baseline, starts where candidate > baseline, largest excess)."""
    lower = sum(c < b for c, b in zip(candidate, baseline))
    higher = sum(c > b for c, b in zip(candidate, baseline))
    excess = max((c - b for c, b in zip(candidate, baseline)), default=0.0)
    return lower, higher, excess


def worst_ratio(candidate, reference):
    """(largest candidate/reference ratio, the reference value where it is): where a ratio target fails."""
    ratio, ref = max(((c / r, r) for c, r in zip(candidate, reference)), key=lambda x: x[0])
    return ratio, ref


def lookahead_reading(short, long, short_mm=20, long_mm=50):
    """The sentence that says what the shorter look-ahead did to the RMSE, case by case."""
    lower, higher, _ = count_lower(short, long)
    n = len(short)
    if lower == n:
        trend = f'lower with L = {short_mm} mm in every case'
    elif higher == n:
        trend = f'higher with L = {short_mm} mm in every case'
    else:
        trend = f'lower with L = {short_mm} mm in {lower} of {n} cases and higher in {higher}'
    return (f'The RMSE is {trend} (median {statistics.median(short):.2f} against '
            f'{statistics.median(long):.2f} mm with L = {long_mm} mm).')


def within(ratios, limit, reached):
    """Target 'reaches the end everywhere and each RMSE within limit× of its reference': the sentence."""
    ok = all(reached) and all(r <= limit for r in ratios)
    return (f'Target {met(ok)}: reached the end {sum(reached)}/{len(reached)}, RMSE within {limit:g}× of the '
            f'plant sim {sum(r <= limit for r in ratios)}/{len(ratios)} (worst ratio {max(ratios):.2f}).')
