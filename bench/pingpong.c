/* bench/pingpong.c — the raw-liblcm baseline of `spine bench transport` and
 * `spine bench stack`: a round trip through liblcm with no codec and no wrapper.
 *
 *   pingpong pong URL PING_CHANNEL PONG_CHANNEL
 *       answers every message on PING_CHANNEL at once (from inside its lcm_handle
 *       handler) with a message on PONG_CHANNEL whose size is the request's bytes 4..8
 *       (big-endian u32) and whose bytes 0..4 echo the request's sequence number.
 *       Runs until killed.
 *   pingpong ping URL PING_CHANNEL PONG_CHANNEL
 *       reads lines "SIZE REPLY_SIZE COUNT PERIOD_US [EXTRA_SIZE]" from stdin; for each,
 *       sends COUNT requests of SIZE bytes one at a time (one per PERIOD_US on an absolute
 *       schedule, as a 1 kHz driver does, or back to back when PERIOD_US is 0), each
 *       followed at once by an EXTRA_SIZE-byte message on channel EXTRA that nobody answers
 *       when EXTRA_SIZE > 0 (what the driver's encoder_t publish after each state costs), waits for the matching answer (lcm_handle_timeout, which
 *       is poll + lcm_handle; 1 s limit) and prints one line: COUNT round-trip times in ns,
 *       publish start to lcm_handle return, -1 for a lost answer. Exits at end of input.
 *
 * Build (done by `spine bench`): cc -O2 bench/pingpong.c $(pkg-config --cflags --libs lcm) */
#define _POSIX_C_SOURCE 200112L
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <lcm/lcm.h>

#define MAX_SIZE (1 << 20)

/* Both buffers come from malloc, as the buffer of lcm-gen's C `_publish` does (and as the
 * Rust side's do): sendmsg copied from a static (BSS) buffer 2-3x faster than from heap
 * memory on the benchmark VM (perf: _copy_from_iter), which made the 64 KB baseline
 * 20-35 us faster than any program that publishes from the heap. BENCHMARKS.md,
 * "transport at 64 KB", has the measurements. */
static uint8_t *out_buf;
static const char *pong_channel;

static int64_t now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

static uint32_t get_u32(const uint8_t *p) {
    return ((uint32_t)p[0] << 24) | ((uint32_t)p[1] << 16) | ((uint32_t)p[2] << 8) | p[3];
}

static void put_u32(uint8_t *p, uint32_t v) {
    p[0] = v >> 24; p[1] = v >> 16; p[2] = v >> 8; p[3] = v;
}

static void on_ping(const lcm_recv_buf_t *rbuf, const char *channel, void *user) {
    (void)channel;
    lcm_t *lcm = user;
    if (rbuf->data_size < 8) return;
    const uint8_t *d = rbuf->data;
    uint32_t reply = get_u32(d + 4);
    if (reply < 8) reply = 8;
    if (reply > MAX_SIZE) reply = MAX_SIZE;
    memcpy(out_buf, d, 4);
    put_u32(out_buf + 4, 0);
    lcm_publish(lcm, pong_channel, out_buf, reply);
}

static uint32_t got_seq;
static int got;

static void on_pong(const lcm_recv_buf_t *rbuf, const char *channel, void *user) {
    (void)channel; (void)user;
    if (rbuf->data_size < 8) return;
    got_seq = get_u32(rbuf->data);
    got = 1;
}

int main(int argc, char **argv) {
    if (argc != 5 || (strcmp(argv[1], "ping") && strcmp(argv[1], "pong"))) {
        fprintf(stderr, "usage: %s ping|pong URL PING_CHANNEL PONG_CHANNEL\n", argv[0]);
        return 2;
    }
    lcm_t *lcm = lcm_create(argv[2]);
    if (!lcm) {
        fprintf(stderr, "pingpong: lcm_create(%s) failed\n", argv[2]);
        return 1;
    }
    pong_channel = argv[4];
    out_buf = malloc(MAX_SIZE);
    uint8_t *ping = malloc(MAX_SIZE);
    if (!out_buf || !ping) {
        fprintf(stderr, "pingpong: out of memory\n");
        return 1;
    }
    /* Write every byte of the answer buffer: untouched BSS maps the kernel's shared zero
     * page, from which sendmsg copies far faster than from real message memory. */
    for (long i = 0; i < MAX_SIZE; i++) out_buf[i] = (uint8_t)(i * 7 + 1);
    if (!strcmp(argv[1], "pong")) {
        lcm_subscribe(lcm, argv[3], on_ping, lcm);
        for (;;) {
            if (lcm_handle(lcm) != 0) return 1;
        }
    }
    lcm_subscribe(lcm, argv[4], on_pong, NULL);
    uint32_t seq = 0;
    long size, reply, count, period_us, extra;
    char line[256];
    while (fgets(line, sizeof line, stdin)) {
        extra = 0;
        if (sscanf(line, "%ld %ld %ld %ld %ld", &size, &reply, &count, &period_us, &extra) < 4)
            continue;
        if (extra < 0) extra = 0;
        if (extra > MAX_SIZE) extra = MAX_SIZE;
        struct timespec next;
        clock_gettime(CLOCK_MONOTONIC, &next);
        if (size < 8) size = 8;
        if (size > MAX_SIZE) size = MAX_SIZE;
        for (long i = 0; i < size; i++) ping[i] = (uint8_t)i;
        for (long k = 0; k < count; k++) {
            seq++;
            put_u32(ping, seq);
            put_u32(ping + 4, (uint32_t)reply);
            if (period_us > 0) {
                next.tv_nsec += period_us * 1000L;
                while (next.tv_nsec >= 1000000000L) {
                    next.tv_nsec -= 1000000000L;
                    next.tv_sec++;
                }
                clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, NULL);
            }
            got = 0;
            int64_t t0 = now_ns();
            lcm_publish(lcm, argv[3], ping, (unsigned)size);
            if (extra > 0) lcm_publish(lcm, "EXTRA", out_buf, (unsigned)extra);
            int64_t rtt = -1;
            for (;;) {
                int rc = lcm_handle_timeout(lcm, 1000);
                if (rc <= 0) break;
                if (got && got_seq == seq) {
                    rtt = now_ns() - t0;
                    break;
                }
            }
            printf(k ? " %lld" : "%lld", (long long)rtt);
        }
        printf("\n");
        fflush(stdout);
    }
    lcm_destroy(lcm);
    return 0;
}
