/* UDP ping-pong probe on 127.0.0.1: a server process echoes datagrams, a client process
 * sends one every period (absolute clock_nanosleep releases) or, closed loop, the next as
 * soon as the reply arrives, and records the round-trip time of each exchange.
 *
 *   probe_udp server                          prints "port N", echoes until a stop datagram
 *                                             (or 30 s without any)
 *   probe_udp client --port N --rate HZ --seconds S [--closed] [--timeout-ms T]
 *                    [--deadlines-ms 1,4,8] [--raw FILE]
 *
 * Client output on stdout: "key value" lines (ns), see probe_summary, plus sent, lost (no
 * reply within the timeout) and stale (a reply that came after its timeout). */
#define _POSIX_C_SOURCE 200809L

#include "probe_common.h"

#include <arpa/inet.h>
#include <errno.h>
#include <math.h>
#include <netinet/in.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

#define PAYLOAD 64 /* bytes per datagram: about a frame of counts */
#define STOP_SEQ UINT64_MAX
#define SERVER_IDLE_MS 30000 /* the server quits after this long without a datagram */
#define CLOSED_MAX_HZ 1e5 /* closed loop: sample room per second of window */

static int udp_socket(uint16_t port)
{
    struct sockaddr_in a;
    int s = socket(AF_INET, SOCK_DGRAM, 0);
    if (s < 0) {
        perror("probe: socket");
        exit(1);
    }
    memset(&a, 0, sizeof a);
    a.sin_family = AF_INET;
    a.sin_port = htons(port);
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (bind(s, (struct sockaddr *)&a, sizeof a) != 0) {
        perror("probe: bind");
        exit(1);
    }
    return s;
}

static int server(void)
{
    unsigned char buf[PAYLOAD];
    struct sockaddr_in a, peer;
    socklen_t len = sizeof a;
    int s = udp_socket(0);
    if (getsockname(s, (struct sockaddr *)&a, &len) != 0) {
        perror("probe: getsockname");
        return 1;
    }
    printf("port %u\n", (unsigned)ntohs(a.sin_port));
    fflush(stdout);
    for (;;) {
        uint64_t seq;
        ssize_t got;
        struct pollfd p;
        p.fd = s;
        p.events = POLLIN;
        p.revents = 0;
        if (poll(&p, 1, SERVER_IDLE_MS) == 0)
            return 0; /* no client any more (it died without its stop datagram) */
        len = sizeof peer;
        got = recvfrom(s, buf, sizeof buf, 0, (struct sockaddr *)&peer, &len);
        if (got < 0) {
            if (errno == EINTR)
                continue;
            perror("probe: recvfrom");
            return 1;
        }
        if (got >= (ssize_t)sizeof seq) {
            memcpy(&seq, buf, sizeof seq);
            if (seq == STOP_SEQ)
                return 0;
        }
        sendto(s, buf, (size_t)got, 0, (struct sockaddr *)&peer, len);
    }
}

/* Wait for the reply to `seq` until `deadline` (ns); 1 if it came, 0 on timeout. Replies to
 * earlier datagrams (after their own timeout) are counted in *stale and skipped. */
static int await_reply(int s, uint64_t seq, int64_t deadline, size_t *stale)
{
    unsigned char buf[PAYLOAD];
    for (;;) {
        struct pollfd p;
        int64_t left = deadline - probe_now_ns();
        uint64_t got_seq;
        if (left <= 0)
            return 0;
        p.fd = s;
        p.events = POLLIN;
        p.revents = 0;
        if (poll(&p, 1, (int)((left + 999999) / 1000000)) <= 0)
            continue; /* timeout (re-checked above) or EINTR */
        if (recv(s, buf, sizeof buf, 0) < (ssize_t)sizeof got_seq)
            continue;
        memcpy(&got_seq, buf, sizeof got_seq);
        if (got_seq == seq)
            return 1;
        (*stale)++;
    }
}

static int client(int argc, char **argv)
{
    struct probe_options o = {250.0, 1.0, 0, {0}, NULL};
    double timeout_ms = 100.0;
    long port = 0;
    int closed = 0, i, s, used;
    unsigned char buf[PAYLOAD];
    struct sockaddr_in to;
    int64_t period, timeout, release, end, *rtt;
    size_t n, k, got = 0, sent = 0, stale = 0;

    for (i = 2; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        if ((used = probe_common_option(a, v, &o)) > 0) {
            i += used - 1;
        } else if (strcmp(a, "--port") == 0) {
            port = probe_int(v, "--port", 1, 65535);
            i++;
        } else if (strcmp(a, "--timeout-ms") == 0) {
            timeout_ms = probe_positive(v, "--timeout-ms");
            i++;
        } else if (strcmp(a, "--closed") == 0) {
            closed = 1;
        } else {
            probe_die("unknown argument", a);
        }
    }
    if (port == 0)
        probe_die("client needs --port", NULL);
    period = (int64_t)llround(1e9 / o.rate);
    timeout = (int64_t)llround(timeout_ms * 1e6);
    if (period < 1000)
        probe_die("--rate too high (period below 1 us)", NULL);
    /* closed loop: as many exchanges as fit in the window, room for one per 10 us */
    if ((closed ? o.seconds * CLOSED_MAX_HZ : o.seconds * o.rate) > 1e8)
        probe_die("--seconds too long (above 1e8 samples)", NULL);
    n = (size_t)llround(closed ? o.seconds * CLOSED_MAX_HZ : o.seconds * o.rate);
    if (n == 0)
        probe_die("--seconds x --rate gives no period", NULL);

    rtt = probe_samples(n);
    s = udp_socket(0);
    memset(&to, 0, sizeof to);
    to.sin_family = AF_INET;
    to.sin_port = htons((uint16_t)port);
    to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (connect(s, (struct sockaddr *)&to, sizeof to) != 0) {
        perror("probe: connect");
        return 1;
    }
    memset(buf, 0, sizeof buf);
    release = probe_now_ns() + period;
    end = probe_now_ns() + (int64_t)llround(o.seconds * 1e9);
    for (k = 0; k < n; k++, release += period) {
        uint64_t seq = k;
        int64_t t0;
        if (closed) {
            if (probe_now_ns() >= end)
                break;
        } else {
            probe_sleep_until(release);
        }
        memcpy(buf, &seq, sizeof seq);
        t0 = probe_now_ns();
        if (send(s, buf, sizeof buf, 0) != (ssize_t)sizeof buf)
            continue; /* not sent: counted as lost (sent - received) */
        sent++;
        if (await_reply(s, seq, t0 + timeout, &stale))
            rtt[got++] = probe_now_ns() - t0;
    }
    if (closed && k == n)
        printf("note sample array full after %zu exchanges\n", n);
    {
        uint64_t stop = STOP_SEQ;
        memcpy(buf, &stop, sizeof stop);
        send(s, buf, sizeof buf, 0);
    }
    printf("period_ns %lld\nattempts %zu\nsent %zu\nlost %zu\nstale %zu\n",
           closed ? 0LL : (long long)period, k, sent, k - got, stale);
    probe_summary(rtt, got, o.deadlines, o.n_deadlines, o.raw);
    free(rtt);
    close(s);
    return 0;
}

int main(int argc, char **argv)
{
    if (argc >= 2 && strcmp(argv[1], "server") == 0)
        return server();
    if (argc >= 2 && strcmp(argv[1], "client") == 0)
        return client(argc, argv);
    probe_die("usage: probe_udp server | probe_udp client --port N [options]", NULL);
    return 2;
}
