/* Periodic wake-up probe: clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME) at a fixed rate,
 * releases t0 + k * period (no skipping: a late wake-up is followed by catch-up wake-ups, as
 * in the rig's executive). Records actual wake - scheduled release of every period.
 *
 *   probe_periodic --rate HZ --seconds S [--fifo PRIO] [--mlock] [--deadlines-ms 1,4,8]
 *                  [--raw FILE]
 *
 * Output on stdout: "key value" lines (ns), see probe_summary; "note ..." lines for the
 * real-time settings (applied, or why not). */
#define _POSIX_C_SOURCE 200809L

#include "probe_common.h"

#include <errno.h>
#include <math.h>
#include <sched.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>

int main(int argc, char **argv)
{
    struct probe_options o = {1000.0, 1.0, 0, {0}, NULL};
    long fifo = 0;
    int lock = 0, i, used;
    int64_t period, release, *lat;
    size_t n, k;

    for (i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        if ((used = probe_common_option(a, v, &o)) > 0) {
            i += used - 1;
        } else if (strcmp(a, "--fifo") == 0) {
            fifo = probe_int(v, "--fifo (SCHED_FIFO priority)", 1, 99);
            i++;
        } else if (strcmp(a, "--mlock") == 0) {
            lock = 1;
        } else {
            probe_die("unknown argument", a);
        }
    }
    period = (int64_t)llround(1e9 / o.rate);
    if (period < 1000)
        probe_die("--rate too high (period below 1 us)", NULL);
    if (o.seconds * o.rate > 1e8)
        probe_die("--seconds x --rate above 1e8 samples", NULL);
    n = (size_t)llround(o.seconds * o.rate);
    if (n == 0)
        probe_die("--seconds x --rate gives no period", NULL);

    lat = probe_samples(n);
    if (lock) {
        if (mlockall(MCL_CURRENT | MCL_FUTURE) == 0)
            printf("note mlockall on\n");
        else
            printf("note mlockall failed: %s\n", strerror(errno));
    }
    if (fifo > 0) {
        struct sched_param sp;
        memset(&sp, 0, sizeof sp);
        sp.sched_priority = (int)fifo;
        if (sched_setscheduler(0, SCHED_FIFO, &sp) == 0)
            printf("note SCHED_FIFO %ld\n", fifo);
        else
            printf("note SCHED_FIFO %ld failed: %s\n", fifo, strerror(errno));
    }
    printf("period_ns %lld\n", (long long)period);

    release = probe_now_ns() + period;
    for (k = 0; k < n; k++, release += period) {
        probe_sleep_until(release);
        lat[k] = probe_now_ns() - release;
    }
    probe_summary(lat, n, o.deadlines, o.n_deadlines, o.raw);
    free(lat);
    return 0;
}
