/* Shared helpers of the native timing probes (see probe_common.h). */
#define _POSIX_C_SOURCE 200809L

#include "probe_common.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

int64_t probe_now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

struct timespec probe_timespec(int64_t ns)
{
    struct timespec ts;
    ts.tv_sec = (time_t)(ns / 1000000000LL);
    ts.tv_nsec = (long)(ns % 1000000000LL);
    return ts;
}

void probe_sleep_until(int64_t ns)
{
    struct timespec ts = probe_timespec(ns);
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) == EINTR) {
    }
}

void probe_die(const char *msg, const char *arg)
{
    fprintf(stderr, "probe: %s%s%s\n", msg, arg ? ": " : "", arg ? arg : "");
    exit(2);
}

double probe_positive(const char *text, const char *what)
{
    char *end = NULL;
    double v;
    if (text == NULL)
        probe_die("missing value for", what);
    errno = 0;
    v = strtod(text, &end);
    if (errno != 0 || end == text || *end != '\0' || !(v > 0.0) || !isfinite(v)) {
        fprintf(stderr, "probe: %s must be a number > 0, got '%s'\n", what, text);
        exit(2);
    }
    return v;
}

long probe_int(const char *text, const char *what, long lo, long hi)
{
    char *end = NULL;
    long v;
    if (text == NULL)
        probe_die("missing value for", what);
    errno = 0;
    v = strtol(text, &end, 10);
    if (errno != 0 || end == text || *end != '\0' || v < lo || v > hi) {
        fprintf(stderr, "probe: %s must be an integer in %ld..%ld, got '%s'\n", what, lo, hi,
                text);
        exit(2);
    }
    return v;
}

int probe_deadlines(const char *text, int64_t *out_ns)
{
    char buf[256];
    char *tok;
    int n = 0;
    if (text == NULL || strlen(text) >= sizeof buf)
        probe_die("bad --deadlines-ms", text);
    strcpy(buf, text);
    for (tok = strtok(buf, ","); tok != NULL; tok = strtok(NULL, ",")) {
        if (n == PROBE_MAX_DEADLINES)
            probe_die("too many deadlines", text);
        out_ns[n++] = (int64_t)llround(probe_positive(tok, "a deadline (ms)") * 1e6);
    }
    return n;
}

int64_t *probe_samples(size_t n)
{
    int64_t *s = malloc((n ? n : 1) * sizeof *s);
    if (s == NULL) {
        fprintf(stderr, "probe: cannot allocate %zu samples\n", n);
        exit(1);
    }
    memset(s, 0, (n ? n : 1) * sizeof *s); /* touch every page before the loop */
    return s;
}

static int cmp_i64(const void *a, const void *b)
{
    int64_t x = *(const int64_t *)a, y = *(const int64_t *)b;
    return (x > y) - (x < y);
}

/* Nearest-rank percentile of sorted samples. */
static int64_t rank(const int64_t *sorted, size_t n, double p)
{
    size_t k = (size_t)ceil(p / 100.0 * (double)n);
    return sorted[k > 0 ? k - 1 : 0];
}

void probe_summary(int64_t *samples, size_t n, const int64_t *deadlines, int n_deadlines,
                   const char *raw_path)
{
    double sum = 0.0;
    size_t i;
    int d;
    if (raw_path != NULL) {
        FILE *f = fopen(raw_path, "wb");
        if (f == NULL || fwrite(samples, sizeof *samples, n, f) != n || fclose(f) != 0) {
            fprintf(stderr, "probe: cannot write %s: %s\n", raw_path, strerror(errno));
            exit(1);
        }
    }
    printf("count %zu\n", n);
    for (d = 0; d < n_deadlines; d++) {
        size_t late = 0;
        for (i = 0; i < n; i++)
            late += samples[i] > deadlines[d];
        printf("late_ns %lld %zu\n", (long long)deadlines[d], late);
    }
    if (n == 0)
        return;
    qsort(samples, n, sizeof *samples, cmp_i64);
    for (i = 0; i < n; i++)
        sum += (double)samples[i];
    printf("min_ns %lld\nmean_ns %.0f\n", (long long)samples[0], sum / (double)n);
    printf("p50_ns %lld\np99_ns %lld\np999_ns %lld\nmax_ns %lld\n",
           (long long)rank(samples, n, 50.0), (long long)rank(samples, n, 99.0),
           (long long)rank(samples, n, 99.9), (long long)samples[n - 1]);
}

int probe_common_option(const char *arg, const char *value, struct probe_options *o)
{
    if (strcmp(arg, "--rate") == 0)
        o->rate = probe_positive(value, "--rate (Hz)");
    else if (strcmp(arg, "--seconds") == 0)
        o->seconds = probe_positive(value, "--seconds");
    else if (strcmp(arg, "--deadlines-ms") == 0)
        o->n_deadlines = probe_deadlines(value, o->deadlines);
    else if (strcmp(arg, "--raw") == 0) {
        if (value == NULL)
            probe_die("missing value for", arg);
        o->raw = value;
    } else
        return 0;
    return 2;
}
