/* clock.h -- the C twin of cosim_common/clock.py: a time kept as a compensated pair (sum, correction),
 * so that many steps of other lengths add up without drift; the same operations in the same order as
 * clock.py's add (the vehicle's and the joint's C models, the same bits as their Python references). */
#ifndef COSIM_CLOCK_H
#define COSIM_CLOCK_H

#include <math.h>

/* part[0] + part[1] += h (Neumaier's compensated sum) */
static inline void clock_add(double part[2], double h)
{
    double s = part[0], c = part[1], t = s + h;
    if (fabs(s) >= fabs(h))
        c += (s - t) + h;
    else
        c += (h - t) + s;
    part[0] = t;
    part[1] = c;
}

#endif
