/* C tests of the mdlg C ABI: plays the recorded PVT5 frames through six
 * joints at 1 kHz and prints the same `checksum 0x... samples N` line as
 * `cargo run --release -p joint-sim --example checksum`, then feeds bad
 * input and checks the status codes. Ends with `N passed, N failed` and
 * exits 1 if any check failed. The same source runs on the host and on a
 * Cortex-M4F under QEMU (m4f/); `pvt5_log.h` (the log's lines) is generated from
 * assets/frames/pvt5.log by run.sh.
 *
 * With MDLG_COUNT_INSTRUCTIONS defined (the M4F build), each tick is timed
 * with a counter that run.sh makes count instructions (QEMU -icount). */
#include <stdint.h>
#include <stdlib.h>
#include <stdio.h>
#include <string.h>

#include "mdlg.h"
#include "pvt5_log.h"

#define JOINTS 6

/* The header's sizes, checked by the compiler (C99: a negative array). */
typedef char size_matches[(sizeof(mdlg_joint_t) == MDLG_JOINT_SIZE) ? 1 : -1];
typedef char align_ok[(MDLG_JOINT_ALIGN % 8 == 0) ? 1 : -1];

static unsigned passed, failed;

static void check(int ok, const char *what) {
    if (ok) {
        passed++;
    } else {
        failed++;
        printf("FAIL: %s\n", what);
    }
}

static int hexval(char c) {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    return -1;
}

/* One candump line "(s.us) iface ID##1HEX": time [us], id, payload.
 * Returns 1, or 0 if malformed. */
static int parse_line(const char *p, uint64_t *t_us, uint32_t *id, uint8_t *data, size_t *len) {
    const char *q;
    uint64_t s = 0, us = 0;
    int digits = 0, h, l;
    if (*p++ != '(') return 0;
    while (*p >= '0' && *p <= '9') s = s * 10 + (uint64_t)(*p++ - '0');
    if (*p++ != '.') return 0;
    while (*p >= '0' && *p <= '9') { us = us * 10 + (uint64_t)(*p++ - '0'); digits++; }
    if (digits != 6 || *p++ != ')' || *p++ != ' ') return 0;
    while (*p && *p != ' ') p++;
    if (*p++ != ' ') return 0;
    *id = 0;
    while ((h = hexval(*p)) >= 0) { *id = *id * 16 + (uint32_t)h; p++; }
    if (p[0] != '#' || p[1] != '#') return 0;
    p += 3; /* "##" and the flags digit */
    *len = 0;
    for (q = p; (h = hexval(q[0])) >= 0 && (l = hexval(q[1])) >= 0; q += 2) {
        if (*len >= 64) return 0;
        data[(*len)++] = (uint8_t)(h * 16 + l);
    }
    if (*q != '\0') return 0;
    *t_us = s * 1000000u + us;
    return 1;
}

static uint32_t fnv1a(uint32_t h, const uint8_t *b, size_t n) {
    size_t i;
    for (i = 0; i < n; i++) { h ^= b[i]; h *= 0x01000193u; }
    return h;
}

#ifdef MDLG_COUNT_INSTRUCTIONS
uint32_t mdlg_counter(void);   /* m4f/startup.c: a count-down timer */
uint32_t mdlg_calibrate(void); /* its counts for 200001 instructions */
static uint32_t tick_worst, frame_worst;
/* Worst per received frame by kind: segment (0x100), time sync (0x020),
 * other. */
static uint32_t seg_worst, sync_worst, other_worst;
static uint64_t tick_sum_all;
static uint32_t ticks_timed;
static uint32_t tick_worst_at, tick_worst_joint;
/* A joint's frames received in this tick period, and the worst of a tick
 * with them (what a drive's servo period must hold). */
static uint32_t frames_this_tick[JOINTS], period_worst, period_worst_at, period_worst_joint;
#endif

static mdlg_joint_t joints[JOINTS];

/* The key of the secured recording (joint_sim::checksum::RECORDING_KEY). */
static const uint8_t RECORDING_KEY[16] = {'m', 'd', 'l', 'g', '-', 't', 'e', 's',
                                          't', '-', 'k', 'e', 'y', '-', '0', '1'};

#ifdef MDLG_COUNT_INSTRUCTIONS
/* Prints the instruction figures of the playback just run (`label`) and
 * clears them for the next. */
static void report_costs(const char *label) {
    /* Counts to instructions with the measured scale (one count is 40
     * instructions if the timer runs at 25 MHz under -icount shift=0). */
    static uint64_t cal;
    int j;
    if (cal == 0) {
        cal = mdlg_calibrate();
        printf("counter: %u counts for 200001 instructions\n", (unsigned)cal);
    }
    printf("%sinstructions per tick per joint: mean %u, worst %u; per frame per joint: worst %u\n",
           label, (unsigned)(tick_sum_all * 200001u / cal / ticks_timed),
           (unsigned)(tick_worst * 200001u / cal), (unsigned)(frame_worst * 200001u / cal));
    printf("%sper frame per joint, worst: segment %u, time sync %u, control %u\n", label,
           (unsigned)(seg_worst * 200001u / cal), (unsigned)(sync_worst * 200001u / cal),
           (unsigned)(other_worst * 200001u / cal));
    printf("%sper tick period per joint (its frames and its tick), worst: %u at tick %u, joint %u; worst tick alone at tick %u, joint %u\n",
           label, (unsigned)(period_worst * 200001u / cal), (unsigned)period_worst_at,
           (unsigned)period_worst_joint, (unsigned)tick_worst_at, (unsigned)tick_worst_joint);
    tick_worst = frame_worst = seg_worst = sync_worst = other_worst = 0;
    tick_sum_all = 0;
    ticks_timed = tick_worst_at = tick_worst_joint = period_worst = period_worst_at = period_worst_joint = 0;
    for (j = 0; j < JOINTS; j++) frames_this_tick[j] = 0;
}
#endif

/* The checksum playback: what joint_sim::checksum::play_log does; with
 * `secure`, the joints hold the recording's key (session floor 0).
 * Prints `<label>checksum 0x... samples N`. */
static void playback(const char *const *log, int lines, int secure, const char *label) {
    mdlg_config_t cfg;
    uint32_t h = 0x811C9DC5u, samples = 0, rejected = 0, tick;
    uint64_t now = 0;
    int j, line = 0;
    uint64_t t_us = 0;
    uint32_t id = 0;
    uint8_t data[64];
    size_t len = 0;
    for (j = 0; j < JOINTS; j++) {
        check(mdlg_config_default(&cfg) == MDLG_STATUS_OK, "config_default");
        cfg.joint = (uint8_t)j;
        cfg.status_period_us = 0;
        check(mdlg_joint_init(&joints[j], &cfg) == MDLG_STATUS_OK, "init");
        if (secure) check(mdlg_joint_secure(&joints[j], RECORDING_KEY, 0) == MDLG_STATUS_OK, "secure");
    }
    for (tick = 0; tick < 60000; tick++) {
        int all_done;
        /* Deliver every frame that arrived by now (as play_log does). */
        while (line < lines) {
            if (!parse_line(log[line], &t_us, &id, data, &len)) {
                rejected++;
                line++;
                continue;
            }
            if (t_us > now) break;
            for (j = 0; j < JOINTS; j++) {
#ifdef MDLG_COUNT_INSTRUCTIONS
                uint32_t c0 = mdlg_counter(), c;
#endif
                MdlgStatus st = mdlg_joint_on_frame(&joints[j], id, data, len, t_us * 1000u);
#ifdef MDLG_COUNT_INSTRUCTIONS
                c = c0 - mdlg_counter();
                if (c > frame_worst) frame_worst = c;
                frames_this_tick[j] += c;
                if (id == 0x100u) {
                    if (c > seg_worst) seg_worst = c;
                } else if (id == 0x020u) {
                    if (c > sync_worst) sync_worst = c;
                } else if (c > other_worst) {
                    other_worst = c;
                }
#endif
                if (st != MDLG_STATUS_OK) rejected++;
            }
            line++;
        }
        all_done = (line == lines);
        for (j = 0; j < JOINTS; j++) {
            mdlg_tick_t out;
            uint8_t b[8];
            uint64_t bits;
            int k;
#ifdef MDLG_COUNT_INSTRUCTIONS
            uint32_t c0 = mdlg_counter(), c;
#endif
            MdlgStatus st = mdlg_joint_tick(&joints[j], now * 1000u, NULL, &out);
#ifdef MDLG_COUNT_INSTRUCTIONS
            c = c0 - mdlg_counter();
            tick_sum_all += c;
            ticks_timed++;
            if (c > tick_worst) {
                tick_worst = c;
                tick_worst_at = tick;
                tick_worst_joint = (uint32_t)j;
            }
            if (c + frames_this_tick[j] > period_worst) {
                period_worst = c + frames_this_tick[j];
                period_worst_at = tick;
                period_worst_joint = (uint32_t)j;
            }
            frames_this_tick[j] = 0;
#endif
            check(st == MDLG_STATUS_OK, "tick");
            memcpy(&bits, &out.position, 8);
            for (k = 0; k < 8; k++) b[k] = (uint8_t)(bits >> (8 * k));
            h = fnv1a(h, b, 8);
            samples++;
            all_done = all_done && (out.mode == MDLG_MODE_FINISHED || out.mode == MDLG_MODE_STOPPED);
        }
        if (all_done) break;
#ifdef DBG_STOP
        if (tick == DBG_STOP) exit(0);
#endif
        now += 1000;
    }
    printf("%schecksum 0x%08x samples %u\n", label, (unsigned)h, (unsigned)samples);
    check(rejected == 0, "every recorded frame accepted");
    if (secure) {
        check(mdlg_joint_session_floor(&joints[0]) == 1, "the recording's session is held");
    }
}

/* A secured joint refuses plain frames, replays and frames before a
 * session with MDLG_STATUS_AUTH and counts them; nothing changes. */
static void secured_refusals(void) {
    mdlg_config_t cfg;
    static mdlg_joint_t sj;
    uint64_t t_us;
    uint32_t id;
    uint8_t data[64];
    size_t len;
    mdlg_tick_t out;
    mdlg_config_default(&cfg);
    check(mdlg_joint_init(&sj, &cfg) == MDLG_STATUS_OK, "init secured");
    check(mdlg_joint_secure(&sj, NULL, 0) == MDLG_STATUS_NULL, "secure NULL key");
    check(mdlg_joint_secure(&sj, RECORDING_KEY, 0) == MDLG_STATUS_OK, "secure");
    /* A plain segment frame: refused. */
    check(parse_line(PVT5_LOG[0], &t_us, &id, data, &len), "parse plain");
    check(mdlg_joint_on_frame(&sj, id, data, len, 0) == MDLG_STATUS_AUTH, "plain frame refused");
    /* A sealed frame before its session's announcement: refused. */
    check(parse_line(PVT5_SECURED_LOG[1], &t_us, &id, data, &len), "parse sealed");
    check(mdlg_joint_on_frame(&sj, id, data, len, 0) == MDLG_STATUS_AUTH, "no session yet");
    /* The announcement, then the frame: taken; again: refused (replay). */
    check(parse_line(PVT5_SECURED_LOG[0], &t_us, &id, data, &len), "parse announcement");
    check(mdlg_joint_on_frame(&sj, id, data, len, 0) == MDLG_STATUS_OK, "announcement");
    check(mdlg_joint_session_floor(&sj) == 1, "session floor 1");
    /* Its repetition (the master sends three) changes nothing. */
    check(mdlg_joint_on_frame(&sj, id, data, len, 0) == MDLG_STATUS_OK, "announcement repeated");
    check(mdlg_joint_session_floor(&sj) == 1, "still session 1");
    check(parse_line(PVT5_SECURED_LOG[1], &t_us, &id, data, &len), "parse sealed");
    check(mdlg_joint_on_frame(&sj, id, data, len, 0) == MDLG_STATUS_OK, "sealed frame");
    check(mdlg_joint_on_frame(&sj, id, data, len, 0) == MDLG_STATUS_AUTH, "sealed frame replayed");
    /* One bit of the MAC flipped: refused. */
    data[len - 1] ^= 1;
    check(mdlg_joint_on_frame(&sj, id, data, len, 0) == MDLG_STATUS_AUTH, "bit flip refused");
    check(mdlg_joint_tick(&sj, 0, NULL, &out) == MDLG_STATUS_OK, "tick");
    check(strcmp(mdlg_strerror(MDLG_STATUS_AUTH), "unknown status") != 0, "strerror auth");
}

/* Bad input returns codes and changes nothing. */
static void bad_input(void) {
    mdlg_config_t cfg;
    mdlg_tick_t before, after;
    mdlg_frame_t f;
    uint8_t junk[64];
    static mdlg_joint_t fresh;
    int i, q0;
    memset(junk, 0xA5, sizeof junk);
    mdlg_config_default(&cfg);
    check(mdlg_joint_init(NULL, &cfg) == MDLG_STATUS_NULL, "init NULL joint");
    check(mdlg_joint_init(&fresh, NULL) == MDLG_STATUS_NULL, "init NULL config");
    check(mdlg_joint_tick(&fresh, 0, NULL, &before) == MDLG_STATUS_UNINIT, "tick before init");
    cfg.stop_accel = -1.0;
    check(mdlg_joint_init(&fresh, &cfg) == MDLG_STATUS_BAD_CONFIG, "negative stop accel");
    mdlg_config_default(&cfg);
    cfg.position_min = 1.0;
    cfg.position_max = -1.0;
    check(mdlg_joint_init(&fresh, &cfg) == MDLG_STATUS_BAD_CONFIG, "empty position range");
    mdlg_config_default(&cfg);
    check(mdlg_joint_init((mdlg_joint_t *)((char *)&fresh + 1), &cfg) == MDLG_STATUS_MISALIGNED,
          "misaligned storage");

    /* Joint 0 after the playback: finished, holding the end of PVT5. */
    check(mdlg_joint_tick(&joints[0], 61000000000ull, NULL, &before) == MDLG_STATUS_OK, "tick");
    q0 = mdlg_joint_queued(&joints[0]);
    check(mdlg_joint_on_frame(&joints[0], 0x100, junk, 9, 0) == MDLG_STATUS_BAD_FRAME, "9-byte FD frame");
    check(mdlg_joint_on_frame(&joints[0], 0x100, junk, 65, 0) == MDLG_STATUS_BAD_FRAME, "65-byte frame");
    check(mdlg_joint_on_frame(&joints[0], 0x900, junk, 8, 0) == MDLG_STATUS_BAD_FRAME, "29-bit id");
    check(mdlg_joint_on_frame(&joints[0], 0x100, NULL, 8, 0) == MDLG_STATUS_NULL, "NULL data");
    check(mdlg_joint_on_frame(&joints[0], 0x100, junk, 64, 0) == MDLG_STATUS_DECODE, "corrupt segment frame");
    check(mdlg_joint_on_frame(&joints[0], 0x100, junk, 2, 0) == MDLG_STATUS_DECODE, "truncated segment frame");
    check(mdlg_joint_on_frame(&joints[0], 0x010, junk, 1, 0) == MDLG_STATUS_DECODE, "truncated control frame");
    check(mdlg_joint_on_frame(&joints[0], 0x7F0, junk, 8, 0) == MDLG_STATUS_DECODE, "unknown identifier");
    /* Every prefix and every single-bit flip of a recorded segment frame. */
    {
        uint64_t t; uint32_t id; uint8_t d[64]; size_t len, k; int bit;
        int parsed = parse_line(PVT5_LOG[0], &t, &id, d, &len);
        unsigned refused = 0, total = 0;
        static mdlg_joint_t probe;
        /* Prefixes that cut the start record (the frame's first 12 bytes
         * cannot hold six joints' start positions) are refused. A longer
         * prefix that ends on a valid CAN-FD length after its last whole
         * row is a well-formed shorter frame (the DLC is CRC-protected on
         * the bus; the frame authentication of the security work is what
         * catches a driver that cuts frames). */
        for (k = 0; k < 12; k++) {
            mdlg_joint_init(&probe, &cfg);
            total++;
            if (mdlg_joint_on_frame(&probe, id, d, k, 0) != MDLG_STATUS_OK) refused++;
        }
        check(refused == total, "every first frame cut inside its start record refused");
        for (k = 0; k < len; k++) {
            for (bit = 0; bit < 8; bit++) {
                MdlgStatus st;
                mdlg_joint_init(&probe, &cfg);
                d[k] ^= (uint8_t)(1u << bit);
                st = mdlg_joint_on_frame(&probe, id, d, len, 0);
                d[k] ^= (uint8_t)(1u << bit);
                /* Accepted or refused with a code, never anything else. */
                check(st == MDLG_STATUS_OK || (st >= MDLG_STATUS_DECODE && st <= MDLG_STATUS_ATOMS),
                      "bit flip answered with a code");
            }
        }
        check(parsed, "first recorded line parses");
    }
    check(mdlg_joint_tick(&joints[0], 61001000000ull, NULL, &after) == MDLG_STATUS_OK, "tick");
    check(after.position == before.position && after.mode == before.mode, "bad frames changed nothing");
    check(mdlg_joint_queued(&joints[0]) == q0, "queue unchanged");
    check(mdlg_joint_status_frame(&joints[0], &f) == MDLG_STATUS_NO_STATUS, "no status when disabled");
    check(mdlg_joint_raise(&joints[0], 99, 0) == MDLG_STATUS_BAD_FAULT, "fault code out of range");
    check(mdlg_joint_raise(&joints[0], MDLG_FAULT_TORQUE, 61002000000ull) == MDLG_STATUS_OK, "raise");
    check(mdlg_joint_tick(&joints[0], 61003000000ull, NULL, &after) == MDLG_STATUS_OK, "tick");
    check(after.fault == MDLG_FAULT_TORQUE, "raised fault reported");
    for (i = -1; i < 20; i++) check(mdlg_strerror(i) != NULL && mdlg_strerror(i)[0] != '\0', "strerror");

    /* Status frames when enabled: due at once after init, then each period. */
    mdlg_config_default(&cfg);
    cfg.status_period_us = 10000;
    check(mdlg_joint_init(&fresh, &cfg) == MDLG_STATUS_OK, "init with status");
    check(mdlg_joint_tick(&fresh, 0, NULL, &after) == MDLG_STATUS_OK && after.status_due, "status due");
    check(mdlg_joint_status_frame(&fresh, &f) == MDLG_STATUS_OK && f.id == 0x200 && f.len > 0,
          "status frame of joint 0");
    check(mdlg_joint_status_frame(&fresh, &f) == MDLG_STATUS_NO_STATUS, "taken once");
}

/* The decoder API: every joint's segments from the recorded stream, each
 * starting in the state the one before it ends in (the carry that makes the
 * reference continuous), and its refusals. */
static void decoder(void) {
    static mdlg_decoder_t dec;
    static mdlg_segment_t segs[64];
    double prev_end[3] = {0, 0, 0}, here[3];
    int j, line, have_prev;
    unsigned total = 0, joins = 0, bad_joins = 0;
    size_t n, k, small;
    uint64_t t;
    uint32_t id;
    uint8_t d[64];
    size_t len;
    check(mdlg_decoder_on_frame(&dec, 0x100, d, 0, segs, 64, &n) == MDLG_STATUS_UNINIT, "decoder before init");
    for (j = 0; j < JOINTS; j++) {
        check(mdlg_decoder_init(&dec, (uint8_t)j, 0.0) == MDLG_STATUS_OK, "decoder init");
        have_prev = 0;
        for (line = 0; line < PVT5_LINES; line++) {
            MdlgStatus st;
            if (!parse_line(PVT5_LOG[line], &t, &id, d, &len)) continue;
            if (id != 0x100) {
                check(mdlg_decoder_on_frame(&dec, id, d, len, segs, 64, &n) == MDLG_STATUS_DECODE,
                      "non-segment frame refused by the decoder");
                continue;
            }
            /* Too little room: refused, the room needed said, nothing changed. */
            st = mdlg_decoder_on_frame(&dec, id, d, len, segs, 0, &small);
            check(st == MDLG_STATUS_OK || (st == MDLG_STATUS_QUEUE_FULL && small > 0), "room check");
            check(mdlg_decoder_on_frame(&dec, id, d, len, segs, 64, &n) == MDLG_STATUS_OK, "segment frame");
            check(st == MDLG_STATUS_OK ? n == 0 : n == small, "room needed is the segments given");
            for (k = 0; k < n; k++) {
                if (have_prev) {
                    double tol = 1e-9 * (1.0 + (prev_end[0] < 0 ? -prev_end[0] : prev_end[0]));
                    double dp = segs[k].p0 - prev_end[0], dv = segs[k].v0 - prev_end[1];
                    joins++;
                    if (dp > tol || dp < -tol || dv > 1e-6 || dv < -1e-6) bad_joins++;
                }
                check(mdlg_segment_eval(&segs[k], segs[k].t0, here) == MDLG_STATUS_OK, "eval");
                check(here[0] == segs[k].p0, "a segment starts at its start state");
                check(mdlg_segment_eval(&segs[k], segs[k].t0 + segs[k].dur, prev_end) == MDLG_STATUS_OK, "eval end");
                have_prev = 1;
                total++;
            }
            /* A repetition of an accepted frame gives no segments. */
            st = mdlg_decoder_on_frame(&dec, id, d, len, segs, 64, &n);
            check(st == MDLG_STATUS_OK && n == 0, "repetition gives nothing");
        }
    }
    /* A decoder for a joint the stream does not have refuses its first
     * frame, and nothing is accepted (the next frame is out of order). */
    check(mdlg_decoder_init(&dec, (uint8_t)JOINTS, 0.0) == MDLG_STATUS_OK, "decoder init, joint 6");
    for (line = 0; line < PVT5_LINES; line++) {
        if (parse_line(PVT5_LOG[line], &t, &id, d, &len) && id == 0x100) {
            check(mdlg_decoder_on_frame(&dec, id, d, len, segs, 64, &n) == MDLG_STATUS_DECODE,
                  "no such joint refused");
        }
    }
    printf("decoder: %u segments, %u joins, %u discontinuous\n", total, joins, bad_joins);
    check(total > 0 && bad_joins == 0, "decoded segments join continuously");
    segs[0].n = 200;
    check(mdlg_segment_eval(&segs[0], 0.0, here) == MDLG_STATUS_BAD_CONFIG, "bad segment refused");
    check(mdlg_segment_eval(NULL, 0.0, here) == MDLG_STATUS_NULL, "NULL segment");
}

int main(void) {
    playback(PVT5_LOG, PVT5_LINES, 0, "");
#ifdef MDLG_COUNT_INSTRUCTIONS
    report_costs("");
#endif
    /* On the joints the plain playback left. */
    bad_input();
    playback(PVT5_SECURED_LOG, PVT5_SECURED_LINES, 1, "secured ");
#ifdef MDLG_COUNT_INSTRUCTIONS
    report_costs("secured ");
#endif
    secured_refusals();
    decoder();
    printf("%u passed, %u failed\n", passed, failed);
    return failed == 0 ? 0 : 1;
}
