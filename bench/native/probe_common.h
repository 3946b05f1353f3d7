/* Shared helpers of the native timing probes: clocks, argument parsing, sample summaries.
 * Plain C99 + POSIX (no GNU extensions). */
#ifndef PROBE_COMMON_H
#define PROBE_COMMON_H

#include <stdint.h>
#include <time.h>

#define PROBE_MAX_DEADLINES 16

/* CLOCK_MONOTONIC now, in ns. */
int64_t probe_now_ns(void);
/* ns -> struct timespec. */
struct timespec probe_timespec(int64_t ns);
/* Sleep until the absolute CLOCK_MONOTONIC time `ns` (retries on EINTR). */
void probe_sleep_until(int64_t ns);
/* Print "probe: <msg>" on stderr and exit with status 2 (bad arguments). */
void probe_die(const char *msg, const char *arg);
/* A strictly positive finite number from `text`, or probe_die naming `what`. */
double probe_positive(const char *text, const char *what);
/* An int in [lo, hi] from `text`, or probe_die naming `what`. */
long probe_int(const char *text, const char *what, long lo, long hi);
/* Parse "1,4,8" (ms) into `out_ns` (at most PROBE_MAX_DEADLINES); returns the count. */
int probe_deadlines(const char *text, int64_t *out_ns);
/* The options both probes take: --rate HZ, --seconds S, --deadlines-ms LIST, --raw FILE. */
struct probe_options {
    double rate, seconds;
    int n_deadlines;
    int64_t deadlines[PROBE_MAX_DEADLINES];
    const char *raw;
};
/* If `arg` is one of those options, parse its `value` into `o` and return how many argv
 * entries it used (2); 0 if it is not one of them. */
int probe_common_option(const char *arg, const char *value, struct probe_options *o);
/* malloc'ed and written-to array of `n` samples (no page faults later), or exit(1). */
int64_t *probe_samples(size_t n);
/* Print the summary lines ("key value", ns) of `n` samples on stdout: count, min, mean,
 * p50, p99, p999, max and "late_ns D COUNT" for each deadline; sorts `samples` in place
 * after writing them unsorted to `raw_path` (binary int64, native endian) if not NULL. */
void probe_summary(int64_t *samples, size_t n, const int64_t *deadlines, int n_deadlines,
                   const char *raw_path);

#endif
