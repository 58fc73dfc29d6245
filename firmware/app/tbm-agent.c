/*
 * tbm-agent: one MPC agent node of the distributed drive controller on a CAN bus.
 *
 *   tbm-agent --id I --motors 1,2 --bus vcan0 [--fd] [--config FILE] [options]
 *
 * Builds one agent (tbm_agent_init with tbm_params_default and tbm_agent_settings_default, then
 * the config file and the command line override), one bus node (tbm_bus_init), opens the CAN
 * interface through the port (tbm_port.h, SocketCAN on Linux) with the node's receive
 * identifiers, and runs the node loop of tbm_node.h (the one the bare-metal image runs) until
 * SIGINT or SIGTERM, telling the user what each pass did.
 *
 * Agent ids and motors are 1-based here (agent 1 owns motors 1,2 by default), 0-based in the
 * library. `--help` lists the options, the config file format and the exit codes; docs/agent.md
 * describes the daemon.
 */
#define _POSIX_C_SOURCE 200809L

#include <ctype.h>
#include <errno.h>
#include <float.h>
#include <math.h>
#include <signal.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "tbm/tbm.h"
#include "tbm/tbm_bus.h"
#include "tbm/tbm_node.h"
#include "tbm/tbm_port.h"

#define PROG "tbm-agent"
#define PROG_VERSION "0.1.0"

/* Exit codes (also in --help and docs/agent.md). */
#define EXIT_CLEAN 0     /* clean shutdown (SIGINT / SIGTERM), --help, --version, --print-config */
#define EXIT_SYSTEM 1    /* other system failure (signal handlers, the ready file) */
#define EXIT_CONFIG 2    /* bad option or configuration */
#define EXIT_CAN_OPEN 3  /* cannot open the CAN interface */
#define EXIT_CAN_IO 4    /* CAN I/O failure at run time */
#define EXIT_LIBRARY 5   /* library error (initialisation or run time) */

/* Longest wait for a frame while the node waits for SYNC only (bounds the reaction to a signal
 * that arrives just before poll()). */
#define IDLE_WAIT_US 100000u
#define MAX_KV 1024
#define CONFIG_MAX_BYTES 65536
#define MAX_STR 256

/* ---- settings and options ------------------------------------------------------------------ */

typedef enum { T_INT, T_DOUBLE, T_BOOL, T_LIST, T_STRING, T_MODE, T_FLAG } val_type_t;

/* Controller settings by name (fields of tbm_agent_settings_t). */
typedef struct {
    const char *name;
    val_type_t type;
    size_t off;
    double lo, hi;         /* range; T_DOUBLE with lo == hi == 0: the open interval (0, 1) */
    const char *help;
} setting_def_t;

#define SOFF(f) offsetof(tbm_agent_settings_t, f)
static const setting_def_t SETTINGS[] = {
    {"Ts_s", T_DOUBLE, SOFF(Ts_s), 0.001, 0.1, "sample time, s"},
    {"horizon", T_INT, SOFF(horizon), 1, TBM_MAX_HORIZON, "prediction horizon Hp, samples"},
    {"block_len", T_LIST, SOFF(block_len), 1, TBM_MAX_HORIZON,
     "input blocks, samples each, comma-separated (sets the number of blocks N); sum <= horizon"},
    {"q_track", T_DOUBLE, SOFF(q_track), 0.0, DBL_MAX, "tracking weight Qy, per (rad/s)^2"},
    {"r_du", T_DOUBLE, SOFF(r_du), 0.0, DBL_MAX, "input-move weight R, per (scaled torque)^2"},
    {"w_share", T_DOUBLE, SOFF(w_share), 0.0, DBL_MAX, "torque-sharing weight (0: off)"},
    {"w_sync", T_DOUBLE, SOFF(w_sync), 0.0, DBL_MAX, "motor-speed sync weight, per (rad/s)^2 (0: off)"},
    {"terminal_cost", T_BOOL, SOFF(terminal_cost), 0, 1, "Riccati terminal cost (0/1)"},
    {"correction_gain", T_DOUBLE, SOFF(correction_gain), 0.0, 1.0, "output-error correction gain"},
    {"correction_motor_side", T_DOUBLE, SOFF(correction_motor_side), 0.0, 1.0,
     "weight of the motor-side cutterhead-speed estimate"},
    {"qp_accuracy", T_DOUBLE, SOFF(qp_accuracy), 0.0, 0.0, "QP accuracy eps (relative), 0 < eps < 1"},
    {"qp_iterations", T_INT, SOFF(qp_iterations), 0, 1000000, "fixed QP iterations (0: the bound of qp_accuracy)"},
    {"qp_max_iterations", T_INT, SOFF(qp_max_iterations), 1, 1000000, "cap of the bound when qp_iterations = 0"},
    {"qp_online", T_BOOL, SOFF(qp_online), 0, 1,
     "stop each solve at the count its warm start certifies, at most the bound (0/1)"},
    {"max_iterations", T_INT, SOFF(max_iterations), 1, 15, "p_max, coordination iterations (same as --iterations)"},
    {"conv_tol_Nm", T_DOUBLE, SOFF(conv_tol_Nm), 0.0, DBL_MAX, "convergence tolerance eps, N m"},
};
#define N_SETTINGS ((int)(sizeof(SETTINGS) / sizeof(SETTINGS[0])))

/* Daemon options (command line --name, config file name; '-' and '_' are the same). */
typedef enum {
    K_ID,
    K_MOTORS,
    K_BUS,
    K_FD,
    K_AGENTS,
    K_N_MOTORS,
    K_MODE,
    K_ITERATIONS,
    K_PARTITION,
    K_MEAS_TIMEOUT,
    K_STEP_TIMEOUT,
    K_VERBOSE,
    K_READY_FILE,
    K_COUNT_
} opt_key_t;

typedef struct {
    const char *name;
    val_type_t type;
    const char *arg;
    const char *help;
} option_def_t;

static const option_def_t OPTIONS[K_COUNT_] = {
    {"id", T_INT, "I", "this agent, 1..agents (required)"},
    {"motors", T_LIST, "LIST", "motors this agent drives, 1-based, e.g. 1,2 (required; must equal its group of the partition)"},
    {"bus", T_STRING, "IFACE", "CAN interface, e.g. vcan0 (required)"},
    {"fd", T_FLAG, NULL, "CAN FD frames (classic CAN by default; config: fd = yes|no)"},
    {"agents", T_INT, "M", "number of agents (default 2; centralized: 1)"},
    {"n-motors", T_INT, "N", "number of motors (default: the length of --partition, else 4)"},
    {"mode", T_MODE, "MODE", "sequential (default) | parallel | decentralized | centralized"},
    {"iterations", T_INT, "P", "p_max, coordination iterations per sample, 1..15 (= max_iterations below)"},
    {"partition", T_LIST, "LIST", "owner agent (1-based) of each motor, e.g. 1,1,2,2 (default: contiguous groups)"},
    {"meas-timeout-ms", T_DOUBLE, "MS", "SYNC -> complete measurements timeout (default: bus defaults below)"},
    {"step-timeout-ms", T_DOUBLE, "MS", "timeout of one upstream sequence / iteration (default: below)"},
    {"verbose", T_FLAG, NULL, "one line per sample on stderr (config: verbose = yes|no)"},
    {"ready-file", T_STRING, "PATH", "write PATH (our pid) once the CAN socket is open; removed at exit"},
};

/* One key = value, from the command line (file == NULL) or a config file line. */
typedef struct {
    char key[40];          /* normalised name ('_' for '-') */
    const char *value;
    const char *file;
    int line;
    int is_setting;        /* 1: a controller setting (index in SETTINGS), 0: an option (opt_key_t) */
    int index;
} kv_t;

typedef struct {
    int have[K_COUNT_];
    long id;
    int motors[TBM_MAX_MOTORS];
    int n_motors_list;
    char bus[MAX_STR];
    int fd;
    long agents;
    long n_motors;
    tbm_mode_t mode;
    int partition[TBM_MAX_MOTORS];
    int n_partition;
    double meas_timeout_ms;
    double step_timeout_ms;
    int verbose;
    char ready_file[MAX_STR * 4];
    int print_config;
} opts_t;

static kv_t g_kv[MAX_KV];
static int g_n_kv;
static char g_config_buf[CONFIG_MAX_BYTES + 1];

/* Everything the node needs, caller-owned (no heap). */
static tbm_agent_t g_agent;
static tbm_agent_build_t g_scratch;
static tbm_bus_node_t g_node;
static tbm_port_t g_port;

static volatile sig_atomic_t g_stop;

/* ---- messages ------------------------------------------------------------------------------ */

static void msg(const char *fmt, ...) __attribute__((format(printf, 1, 2)));
static void msg(const char *fmt, ...)
{
    va_list ap;
    fputs(PROG ": ", stderr);
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fputc('\n', stderr);
}

/* Where a key = value came from, for messages: "--agents", "--set horizon", "FILE:12: horizon". */
static const char *where(const kv_t *kv, char *buf, size_t size)
{
    size_t i;
    if (kv->file != NULL) {
        snprintf(buf, size, "%s:%d: %s", kv->file, kv->line, kv->key);
    } else if (kv->is_setting) {
        snprintf(buf, size, "--set %s", kv->key);
    } else {
        snprintf(buf, size, "--%s", OPTIONS[kv->index].name);
    }
    for (i = 0; kv->file == NULL && !kv->is_setting && buf[i] != '\0'; ++i) {
        if (buf[i] == '_') {
            buf[i] = '-';
        }
    }
    return buf;
}

static int bad(const kv_t *kv, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static int bad(const kv_t *kv, const char *fmt, ...)
{
    char w[MAX_STR * 2];
    va_list ap;
    fprintf(stderr, PROG ": %s: ", where(kv, w, sizeof(w)));
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fputc('\n', stderr);
    return EXIT_CONFIG;
}

/* ---- value parsing ------------------------------------------------------------------------- */

static int parse_long(const char *s, long *out)
{
    char *end;
    long v;
    if (s == NULL || *s == '\0' || isspace((unsigned char)*s)) {
        return 0;
    }
    errno = 0;
    v = strtol(s, &end, 10);
    if (errno != 0 || *end != '\0') {
        return 0;
    }
    *out = v;
    return 1;
}

static int parse_double(const char *s, double *out)
{
    char *end;
    double v;
    if (s == NULL || *s == '\0' || isspace((unsigned char)*s)) {
        return 0;
    }
    errno = 0;
    v = strtod(s, &end);
    if (errno != 0 || *end != '\0' || !isfinite(v)) {
        return 0;
    }
    *out = v;
    return 1;
}

static int parse_bool(const char *s, int *out)
{
    static const char *const yes[] = {"1", "yes", "true", "on"};
    static const char *const no[] = {"0", "no", "false", "off"};
    size_t i;
    for (i = 0; i < sizeof(yes) / sizeof(yes[0]); ++i) {
        if (strcmp(s, yes[i]) == 0) {
            *out = 1;
            return 1;
        }
        if (strcmp(s, no[i]) == 0) {
            *out = 0;
            return 1;
        }
    }
    return 0;
}

/* Comma-separated integers in [lo, hi]; returns the count, or -1 with a reason in *why. */
static int parse_list(const char *s, long lo, long hi, int *out, int max, const char **why)
{
    char item[64];
    int count = 0;
    const char *p = s;
    for (;;) {
        const char *comma = strchr(p, ',');
        size_t len = comma != NULL ? (size_t)(comma - p) : strlen(p);
        long v;
        while (len > 0u && isspace((unsigned char)*p)) {
            ++p;
            --len;
        }
        while (len > 0u && isspace((unsigned char)p[len - 1u])) {
            --len;
        }
        if (len == 0u || len >= sizeof(item)) {
            *why = "expected comma-separated integers";
            return -1;
        }
        memcpy(item, p, len);
        item[len] = '\0';
        if (!parse_long(item, &v)) {
            *why = "expected comma-separated integers";
            return -1;
        }
        if (v < lo || v > hi) {
            *why = "entry out of range";
            return -1;
        }
        if (count >= max) {
            *why = "too many entries";
            return -1;
        }
        out[count++] = (int)v;
        if (comma == NULL) {
            return count;
        }
        p = comma + 1;
    }
}

static int mode_from_name(const char *s, tbm_mode_t *m)
{
    int i;
    for (i = 0; i < (int)TBM_MODE_COUNT_; ++i) {
        if (strcmp(s, tbm_mode_str((tbm_mode_t)i)) == 0) {
            *m = (tbm_mode_t)i;
            return 1;
        }
    }
    return 0;
}

static const char *mode_name(tbm_mode_t m)
{
    return tbm_mode_str(m);
}

/* ---- keys ---------------------------------------------------------------------------------- */

static void normalise(const char *in, size_t len, char *out, size_t size)
{
    size_t i;
    for (i = 0; i < len && i + 1u < size; ++i) {
        out[i] = in[i] == '-' ? '_' : in[i];
    }
    out[i] = '\0';
}

static int same_name(const char *a, const char *b)
{
    for (; *a != '\0' && *b != '\0'; ++a, ++b) {
        const char ca = *a == '-' ? '_' : (char)tolower((unsigned char)*a);
        const char cb = *b == '-' ? '_' : (char)tolower((unsigned char)*b);
        if (ca != cb) {
            return 0;
        }
    }
    return *a == '\0' && *b == '\0';
}

static int find_option(const char *name)
{
    int i;
    for (i = 0; i < (int)K_COUNT_; ++i) {
        if (same_name(name, OPTIONS[i].name)) {
            return i;
        }
    }
    return -1;
}

static int find_setting(const char *name)
{
    int i;
    for (i = 0; i < N_SETTINGS; ++i) {
        if (same_name(name, SETTINGS[i].name)) {
            return i;
        }
    }
    return -1;
}

static void list_settings(FILE *out)
{
    int i;
    for (i = 0; i < N_SETTINGS; ++i) {
        fprintf(out, "%s%s", i ? ", " : "", SETTINGS[i].name);
    }
}

static kv_t *add_kv(void)
{
    if (g_n_kv >= MAX_KV) {
        msg("too many options (at most %d)", MAX_KV);
        return NULL;
    }
    memset(&g_kv[g_n_kv], 0, sizeof(g_kv[0]));
    return &g_kv[g_n_kv++];
}

/* ---- command line -------------------------------------------------------------------------- */

static void usage(FILE *out)
{
    tbm_agent_settings_t s;
    tbm_bus_settings_t b;
    int i;

    fprintf(out,
            "usage: " PROG " --id I --motors LIST --bus IFACE [--fd] [--config FILE] [options]\n"
            "\n"
            "One MPC agent node of the TBM cutterhead drive controller on a CAN bus (SocketCAN).\n"
            "Agent ids and motors are 1-based (by default agent 1 of 2 owns motors 1,2 of 4).\n"
            "\n"
            "options (--name VALUE or --name=VALUE):\n");
    for (i = 0; i < (int)K_COUNT_; ++i) {
        char left[64];
        snprintf(left, sizeof(left), "--%s%s%s", OPTIONS[i].name, OPTIONS[i].arg ? " " : "",
                 OPTIONS[i].arg ? OPTIONS[i].arg : "");
        fprintf(out, "  %-22s %s\n", left, OPTIONS[i].help);
    }
    fprintf(out,
            "  %-22s %s\n  %-22s %s\n  %-22s %s\n  %-22s %s\n  %-22s %s\n  %-22s %s\n",
            "--no-fd", "classic CAN (overrides fd = yes of a config file)",
            "--set KEY=VALUE", "a controller setting (below); repeatable",
            "--config FILE", "read options and settings from FILE (the command line wins)",
            "--print-config", "print the resolved configuration (a valid config file) and exit 0, without CAN",
            "--help", "this text",
            "--version", "program and library version");
    fprintf(out, "\ncontroller settings (--set KEY=VALUE or config lines; defaults for 4 motors, 2 agents):\n");
    if (tbm_agent_settings_default(&s, 4, 2, TBM_MODE_SEQUENTIAL) == TBM_OK) {
        for (i = 0; i < N_SETTINGS; ++i) {
            const setting_def_t *d = &SETTINGS[i];
            const char *field = (const char *)&s + d->off;
            char val[MAX_STR];
            if (d->type == T_DOUBLE) {
                snprintf(val, sizeof(val), "%.15g", *(const double *)(const void *)field);
            } else if (d->type == T_LIST) {
                size_t used = 0u;
                int b2;
                val[0] = '\0';
                for (b2 = 0; b2 < s.n_blocks && used < sizeof(val); ++b2) {
                    used += (size_t)snprintf(val + used, sizeof(val) - used, "%s%d", b2 ? "," : "", s.block_len[b2]);
                }
            } else {
                snprintf(val, sizeof(val), "%d", *(const int *)(const void *)field);
            }
            fprintf(out, "  %-22s %s (default %s)\n", d->name, d->help, val);
        }
    }
    tbm_bus_settings_default(&b);
    fprintf(out,
            "\nconfig file: one 'key = value' per line ('#' starts a comment); keys are the option names\n"
            "without '--' ('-' or '_') and the controller settings, e.g.\n"
            "    agents = 2\n    partition = 1,1,2,2\n    mode = sequential\n    horizon = 300\n"
            "\nbus defaults: measurement timeout %.15g ms, step timeout %.15g ms\n"
            "\nexit codes:\n"
            "  0  clean shutdown (SIGINT or SIGTERM), --help, --version, --print-config\n"
            "  1  other system failure (installing the signal handlers, writing the ready file)\n"
            "  2  bad option or configuration\n"
            "  3  cannot open the CAN interface (the reason follows, e.g. no SocketCAN in this kernel)\n"
            "  4  CAN I/O failure at run time\n"
            "  5  library error (initialisation or run time)\n",
            (double)b.meas_timeout_us / 1000.0, (double)b.step_timeout_us / 1000.0);
}

static void version(void)
{
    printf(PROG " " PROG_VERSION " (libtbm %d.%d.%d, tbm_real_t %s, TBM_MAX_MOTORS %d, TBM_MAX_AGENTS %d)\n",
           TBM_VERSION_MAJOR, TBM_VERSION_MINOR, TBM_VERSION_PATCH, TBM_USE_DOUBLE ? "double" : "float",
           TBM_MAX_MOTORS, TBM_MAX_AGENTS);
}

/* Command line into g_kv; *config gets the last --config. */
static int parse_argv(int argc, char **argv, const char **config, opts_t *o)
{
    int i;
    for (i = 1; i < argc; ++i) {
        const char *a = argv[i];
        const char *eq;
        const char *value = NULL;
        char name[40];
        size_t len;
        int k;
        kv_t *kv;

        if (strncmp(a, "--", 2) != 0 || a[2] == '\0') {
            msg("unexpected argument '%s' (see --help)", a);
            return EXIT_CONFIG;
        }
        a += 2;
        eq = strchr(a, '=');
        len = eq != NULL ? (size_t)(eq - a) : strlen(a);
        if (len >= sizeof(name)) {
            msg("unknown option '--%.*s' (see --help)", (int)len, a);
            return EXIT_CONFIG;
        }
        memcpy(name, a, len);
        name[len] = '\0';
        if (eq != NULL) {
            value = eq + 1;
        }
        if (strcmp(name, "print-config") == 0 || strcmp(name, "no-fd") == 0) {
            if (value != NULL) {
                msg("option --%s takes no value", name);
                return EXIT_CONFIG;
            }
            if (name[0] == 'p') {
                o->print_config = 1;
                continue;
            }
            kv = add_kv();
            if (kv == NULL) {
                return EXIT_CONFIG;
            }
            normalise("fd", 2u, kv->key, sizeof(kv->key));
            kv->value = "0";
            kv->index = K_FD;
            continue;
        }
        k = find_option(name);
        if (k < 0 && strcmp(name, "config") != 0 && strcmp(name, "set") != 0) {
            msg("unknown option '--%s' (see --help)", name);
            return EXIT_CONFIG;
        }
        if (k >= 0 && OPTIONS[k].type == T_FLAG) {
            if (value != NULL) {
                msg("option --%s takes no value", name);
                return EXIT_CONFIG;
            }
            value = "1";
        } else if (value == NULL) {
            if (i + 1 >= argc) {
                msg("option --%s needs a value (see --help)", name);
                return EXIT_CONFIG;
            }
            value = argv[++i];
        }
        if (strcmp(name, "config") == 0) {
            *config = value;
            continue;
        }
        kv = add_kv();
        if (kv == NULL) {
            return EXIT_CONFIG;
        }
        kv->value = value;
        if (strcmp(name, "set") == 0) {
            const char *e = strchr(value, '=');
            int s;
            if (e == NULL || e == value) {
                msg("--set %s: expected KEY=VALUE", value);
                return EXIT_CONFIG;
            }
            normalise(value, (size_t)(e - value), kv->key, sizeof(kv->key));
            s = find_setting(kv->key);
            if (s < 0) {
                fprintf(stderr, PROG ": --set: unknown setting '%.*s' (settings: ", (int)(e - value), value);
                list_settings(stderr);
                fprintf(stderr, ")\n");
                return EXIT_CONFIG;
            }
            kv->is_setting = 1;
            kv->index = s;
            kv->value = e + 1;
        } else {
            normalise(name, strlen(name), kv->key, sizeof(kv->key));
            kv->index = k;
        }
    }
    return 0;
}

/* ---- config file --------------------------------------------------------------------------- */

static char *trim(char *s)
{
    char *e;
    while (isspace((unsigned char)*s)) {
        ++s;
    }
    e = s + strlen(s);
    while (e > s && isspace((unsigned char)e[-1])) {
        *--e = '\0';
    }
    return s;
}

static int read_config(const char *path)
{
    FILE *f;
    size_t n;
    char *line;
    int lineno = 0;

    f = fopen(path, "r");
    if (f == NULL) {
        msg("cannot read config file '%s': %s", path, strerror(errno));
        return EXIT_CONFIG;
    }
    n = fread(g_config_buf, 1u, CONFIG_MAX_BYTES + 1u, f);
    if (ferror(f)) {
        msg("cannot read config file '%s': %s", path, strerror(errno));
        fclose(f);
        return EXIT_CONFIG;
    }
    fclose(f);
    if (n > CONFIG_MAX_BYTES) {
        msg("config file '%s' is larger than %d bytes", path, CONFIG_MAX_BYTES);
        return EXIT_CONFIG;
    }
    g_config_buf[n] = '\0';
    if (memchr(g_config_buf, '\0', n) != NULL) {
        msg("%s: not a text file", path);
        return EXIT_CONFIG;
    }
    line = g_config_buf;
    while (line != NULL) {
        char *next = strchr(line, '\n');
        char *hash, *eq, *key, *value;
        kv_t *kv;
        int k, s;

        if (next != NULL) {
            *next++ = '\0';
        }
        ++lineno;
        hash = strchr(line, '#');
        if (hash != NULL) {
            *hash = '\0';
        }
        key = trim(line);
        line = next;
        if (*key == '\0') {
            continue;
        }
        eq = strchr(key, '=');
        if (eq == NULL) {
            msg("%s:%d: expected 'key = value', got '%s'", path, lineno, key);
            return EXIT_CONFIG;
        }
        *eq = '\0';
        value = trim(eq + 1);
        key = trim(key);
        if (*key == '\0') {
            msg("%s:%d: expected 'key = value' (no key before '=')", path, lineno);
            return EXIT_CONFIG;
        }
        k = find_option(key);
        s = k < 0 ? find_setting(key) : -1;
        if (k < 0 && s < 0) {
            fprintf(stderr, PROG ": %s:%d: unknown key '%s' (options: ", path, lineno, key);
            for (k = 0; k < (int)K_COUNT_; ++k) {
                fprintf(stderr, "%s, ", OPTIONS[k].name);
            }
            fprintf(stderr, "settings: ");
            list_settings(stderr);
            fprintf(stderr, ")\n");
            return EXIT_CONFIG;
        }
        kv = add_kv();
        if (kv == NULL) {
            return EXIT_CONFIG;
        }
        normalise(key, strlen(key), kv->key, sizeof(kv->key));
        kv->value = value;
        kv->file = path;
        kv->line = lineno;
        kv->is_setting = s >= 0;
        kv->index = s >= 0 ? s : k;
    }
    return 0;
}

/* ---- applying ------------------------------------------------------------------------------ */

static int apply_option(opts_t *o, const kv_t *kv)
{
    const char *v = kv->value;
    const char *why = NULL;
    long l;
    double d;
    int b, count;

    switch ((opt_key_t)kv->index) {
    case K_ID:
    case K_AGENTS:
    case K_N_MOTORS:
    case K_ITERATIONS:
        if (!parse_long(v, &l)) {
            return bad(kv, "not an integer: '%s'", v);
        }
        if (kv->index == K_ID) {
            if (l < 1) {
                return bad(kv, "agent ids are 1-based: %ld is not a valid id", l);
            }
            o->id = l;
        } else if (kv->index == K_AGENTS) {
            if (l < 1 || l > TBM_MAX_AGENTS || l > TBM_BUS_MAX_AGENTS) {
                return bad(kv, "%ld agents: need 1..%d", l,
                           TBM_MAX_AGENTS < TBM_BUS_MAX_AGENTS ? TBM_MAX_AGENTS : TBM_BUS_MAX_AGENTS);
            }
            o->agents = l;
        } else if (kv->index == K_N_MOTORS) {
            if (l < 1 || l > TBM_MAX_MOTORS) {
                return bad(kv, "%ld motors: need 1..%d", l, TBM_MAX_MOTORS);
            }
            o->n_motors = l;
        } else {
            return 0; /* applied as the setting max_iterations (range checked there) */
        }
        break;
    case K_MOTORS:
        count = parse_list(v, 1, TBM_MAX_MOTORS, o->motors, TBM_MAX_MOTORS, &why);
        if (count < 0) {
            return bad(kv, "%s: '%s' (motors are 1-based, 1..%d)", why, v, TBM_MAX_MOTORS);
        }
        o->n_motors_list = count;
        break;
    case K_PARTITION:
        count = parse_list(v, 1, TBM_MAX_AGENTS, o->partition, TBM_MAX_MOTORS, &why);
        if (count < 0) {
            return bad(kv, "%s: '%s' (the owner agent, 1-based, of each motor)", why, v);
        }
        o->n_partition = count;
        break;
    case K_BUS:
        if (*v == '\0' || strlen(v) >= TBM_PORT_IFNAME_MAX) {
            return bad(kv, "interface name must have 1..%d characters: '%s'", TBM_PORT_IFNAME_MAX - 1, v);
        }
        snprintf(o->bus, sizeof(o->bus), "%s", v);
        break;
    case K_READY_FILE:
        if (*v == '\0' || strlen(v) + 32u >= sizeof(o->ready_file)) {
            return bad(kv, "empty or too long path");
        }
        snprintf(o->ready_file, sizeof(o->ready_file), "%s", v);
        break;
    case K_FD:
    case K_VERBOSE:
        if (!parse_bool(v, &b)) {
            return bad(kv, "expected yes/no (1/0, true/false, on/off): '%s'", v);
        }
        if (kv->index == K_FD) {
            o->fd = b;
        } else {
            o->verbose = b;
        }
        break;
    case K_MODE:
        if (!mode_from_name(v, &o->mode)) {
            return bad(kv, "unknown mode '%s' (sequential, parallel, decentralized, centralized)", v);
        }
        break;
    case K_MEAS_TIMEOUT:
    case K_STEP_TIMEOUT:
        if (!parse_double(v, &d)) {
            return bad(kv, "not a number: '%s'", v);
        }
        if (!(d >= 0.001 && d <= 60000.0)) {
            return bad(kv, "%g ms: need 0.001..60000 ms", d);
        }
        if (kv->index == K_MEAS_TIMEOUT) {
            o->meas_timeout_ms = d;
        } else {
            o->step_timeout_ms = d;
        }
        break;
    case K_COUNT_:
    default:
        return bad(kv, "internal error: unknown option");
    }
    o->have[kv->index] = 1;
    return 0;
}

static int apply_setting(tbm_agent_settings_t *s, const kv_t *kv, int index)
{
    const setting_def_t *d = &SETTINGS[index];
    char *field = (char *)s + d->off;
    const char *v = kv->value;
    const char *why = NULL;
    long l;
    double x;
    int b, count;

    switch (d->type) {
    case T_INT:
        if (!parse_long(v, &l)) {
            return bad(kv, "not an integer: '%s'", v);
        }
        if ((double)l < d->lo || (double)l > d->hi) {
            return bad(kv, "%ld is out of range %.15g..%.15g", l, d->lo, d->hi);
        }
        *(int *)(void *)field = (int)l;
        break;
    case T_DOUBLE:
        if (!parse_double(v, &x)) {
            return bad(kv, "not a number: '%s'", v);
        }
        if (d->lo == 0.0 && d->hi == 0.0) {
            if (!(x > 0.0 && x < 1.0)) {
                return bad(kv, "%.15g is out of range (need 0 < value < 1)", x);
            }
        } else if (x < d->lo || x > d->hi) {
            if (d->hi >= DBL_MAX) {
                return bad(kv, "%.15g is out of range (need >= %.15g)", x, d->lo);
            }
            return bad(kv, "%.15g is out of range %.15g..%.15g", x, d->lo, d->hi);
        }
        *(double *)(void *)field = x;
        break;
    case T_BOOL:
        if (!parse_bool(v, &b)) {
            return bad(kv, "expected yes/no (1/0, true/false, on/off): '%s'", v);
        }
        *(int *)(void *)field = b;
        break;
    case T_LIST:
        count = parse_list(v, (long)d->lo, (long)d->hi, s->block_len, TBM_MAX_BLOCKS, &why);
        if (count < 0) {
            return bad(kv, "%s: '%s' (1..%d blocks of 1..%d samples)", why, v, TBM_MAX_BLOCKS, TBM_MAX_HORIZON);
        }
        s->n_blocks = count;
        break;
    case T_STRING:
    case T_MODE:
    case T_FLAG:
    default:
        return bad(kv, "internal error: bad setting type");
    }
    return 0;
}

static int is_library_config_error(tbm_err_t e)
{
    return e == TBM_ERR_SIZE || e == TBM_ERR_PARAM || e == TBM_ERR_SAMPLE_TIME || e == TBM_ERR_HORIZON ||
           e == TBM_ERR_PARTITION || e == TBM_ERR_WEIGHT || e == TBM_ERR_LIMITS || e == TBM_ERR_MODE ||
           e == TBM_ERR_SETTING;
}

static void format_list(char *buf, size_t size, const int *v, int n, int plus)
{
    size_t used = 0u;
    int i;
    buf[0] = '\0';
    for (i = 0; i < n && used < size; ++i) {
        used += (size_t)snprintf(buf + used, size - used, "%s%d", i ? "," : "", v[i] + plus);
    }
}

/*
 * Resolve the configuration: defaults, then the config file, then the command line; build the
 * agent and the node. Returns 0 or an exit code (message printed).
 */
static int configure(int argc, char **argv, opts_t *o, tbm_agent_settings_t *s, tbm_bus_settings_t *bs)
{
    const char *config = NULL;
    tbm_params_t params;
    tbm_err_t err;
    int rc, i, n, M, sum;
    int owned[TBM_MAX_MOTORS];
    int n_owned = 0;
    int seen[TBM_MAX_MOTORS];

    memset(o, 0, sizeof(*o));
    o->mode = TBM_MODE_SEQUENTIAL;
    rc = parse_argv(argc, argv, &config, o);
    if (rc != 0) {
        return rc;
    }
    /* The config file's lines go before the command line's (the command line wins). */
    if (config != NULL) {
        static kv_t cli[MAX_KV];
        int n_cli = g_n_kv;
        memcpy(cli, g_kv, (size_t)n_cli * sizeof(kv_t));
        g_n_kv = 0;
        rc = read_config(config);
        if (rc != 0) {
            return rc;
        }
        if (g_n_kv + n_cli > MAX_KV) {
            msg("too many options (at most %d)", MAX_KV);
            return EXIT_CONFIG;
        }
        memcpy(g_kv + g_n_kv, cli, (size_t)n_cli * sizeof(kv_t));
        g_n_kv += n_cli;
    }

    for (i = 0; i < g_n_kv; ++i) {
        if (!g_kv[i].is_setting) {
            rc = apply_option(o, &g_kv[i]);
            if (rc != 0) {
                return rc;
            }
        }
    }

    /* Structure: motors, agents, mode, partition. */
    if (o->have[K_N_MOTORS]) {
        n = (int)o->n_motors;
        if (o->have[K_PARTITION] && o->n_partition != n) {
            msg("--partition has %d entries but there are %d motors (--n-motors)", o->n_partition, n);
            return EXIT_CONFIG;
        }
    } else {
        n = o->have[K_PARTITION] ? o->n_partition : 4;
    }
    if (o->mode == TBM_MODE_CENTRALIZED) {
        if (o->have[K_AGENTS] && o->agents != 1) {
            msg("mode centralized runs one agent that owns every motor: use --agents 1 (or leave it out), not %ld",
                o->agents);
            return EXIT_CONFIG;
        }
        M = 1;
    } else {
        M = o->have[K_AGENTS] ? (int)o->agents : 2;
    }
    if (M > n) {
        msg("%d agents for %d motors: every agent needs at least one motor", M, n);
        return EXIT_CONFIG;
    }
    if (!o->have[K_ID]) {
        msg("missing --id (this agent, 1..%d)", M);
        return EXIT_CONFIG;
    }
    if (o->id > M) {
        msg("--id %ld: there are %d agents (ids 1..%d)", o->id, M, M);
        return EXIT_CONFIG;
    }
    if (!o->have[K_BUS]) {
        msg("missing --bus (the CAN interface, e.g. --bus vcan0)");
        return EXIT_CONFIG;
    }
    err = tbm_agent_settings_default(s, n, M, o->mode);
    if (err != TBM_OK) {
        msg("cannot build the default settings for %d motors, %d agents: %s", n, M, tbm_err_str(err));
        return is_library_config_error(err) ? EXIT_CONFIG : EXIT_LIBRARY;
    }
    if (o->have[K_PARTITION]) {
        int count[TBM_MAX_AGENTS];
        memset(count, 0, sizeof(count));
        for (i = 0; i < n; ++i) {
            if (o->partition[i] > M) {
                msg("--partition: motor %d is owned by agent %d, but there are %d agents", i + 1, o->partition[i], M);
                return EXIT_CONFIG;
            }
            count[o->partition[i] - 1]++;
            s->agent_of_motor[i] = o->partition[i] - 1;
        }
        for (i = 0; i < M; ++i) {
            if (count[i] == 0) {
                msg("--partition: agent %d owns no motor (every agent needs at least one)", i + 1);
                return EXIT_CONFIG;
            }
        }
    }
    for (i = 0; i < n; ++i) {
        if (s->agent_of_motor[i] == (int)o->id - 1) {
            owned[n_owned++] = i;
        }
    }
    if (!o->have[K_MOTORS]) {
        char g[MAX_STR];
        format_list(g, sizeof(g), owned, n_owned, 1);
        msg("missing --motors (the motors agent %ld drives; with this partition: --motors %s)", o->id, g);
        return EXIT_CONFIG;
    }
    memset(seen, 0, sizeof(seen));
    {
        int match = o->n_motors_list == n_owned;
        for (i = 0; i < o->n_motors_list; ++i) {
            const int m = o->motors[i] - 1;
            if (m >= n) {
                msg("--motors: motor %d does not exist (there are %d motors)", m + 1, n);
                return EXIT_CONFIG;
            }
            if (seen[m]) {
                msg("--motors: motor %d is listed twice", m + 1);
                return EXIT_CONFIG;
            }
            seen[m] = 1;
            if (s->agent_of_motor[m] != (int)o->id - 1) {
                match = 0;
            }
        }
        if (!match) {
            char want[MAX_STR], got[MAX_STR], part[MAX_STR];
            format_list(want, sizeof(want), owned, n_owned, 1);
            format_list(got, sizeof(got), o->motors, o->n_motors_list, 0);
            format_list(part, sizeof(part), s->agent_of_motor, n, 1);
            msg("--motors %s does not match the partition %s: agent %ld owns motors %s", got, part, o->id, want);
            return EXIT_CONFIG;
        }
    }

    /* Controller settings, in order (config file, then command line). */
    for (i = 0; i < g_n_kv; ++i) {
        if (g_kv[i].is_setting) {
            rc = apply_setting(s, &g_kv[i], g_kv[i].index);
        } else if (g_kv[i].index == K_ITERATIONS) {
            rc = apply_setting(s, &g_kv[i], find_setting("max_iterations"));
        } else {
            rc = 0;
        }
        if (rc != 0) {
            return rc;
        }
    }
    sum = 0;
    for (i = 0; i < s->n_blocks; ++i) {
        sum += s->block_len[i];
    }
    if (sum > s->horizon) {
        char bl[MAX_STR];
        format_list(bl, sizeof(bl), s->block_len, s->n_blocks, 0);
        msg("the input blocks %s span %d samples, more than the horizon %d: set block_len too", bl, sum, s->horizon);
        return EXIT_CONFIG;
    }
    if (n_owned * s->n_blocks > TBM_MAX_NZ) {
        msg("agent %ld has %d motors x %d blocks = %d QP variables, more than TBM_MAX_NZ = %d of this build", o->id,
            n_owned, s->n_blocks, n_owned * s->n_blocks, TBM_MAX_NZ);
        return EXIT_CONFIG;
    }
    err = tbm_agent_settings_check(s, n);
    if (err != TBM_OK) {
        msg("configuration rejected by the library: %s", tbm_err_str(err));
        return is_library_config_error(err) ? EXIT_CONFIG : EXIT_LIBRARY;
    }

    tbm_bus_settings_default(bs);
    bs->kind = o->fd ? TBM_BUS_FD : TBM_BUS_CLASSIC;
    if (o->have[K_MEAS_TIMEOUT]) {
        bs->meas_timeout_us = (uint32_t)lround(o->meas_timeout_ms * 1000.0);
    }
    if (o->have[K_STEP_TIMEOUT]) {
        bs->step_timeout_us = (uint32_t)lround(o->step_timeout_ms * 1000.0);
    }

    err = tbm_params_default(&params, n);
    if (err == TBM_OK) {
        err = tbm_agent_init(&g_agent, (int)o->id - 1, &params, s, &g_scratch);
    }
    if (err != TBM_OK) {
        msg("cannot build agent %ld: %s", o->id, tbm_err_str(err));
        return is_library_config_error(err) ? EXIT_CONFIG : EXIT_LIBRARY;
    }
    err = tbm_bus_init(&g_node, &g_agent, bs);
    if (err == TBM_ERR_SIZE) {
        msg("cannot build the bus node of agent %ld: an agent's torque sequence needs more than %d SEQ frames "
            "on %s CAN (use --fd, or fewer motors or blocks per agent)", o->id, TBM_PROTO_SEQ_MAX_CHUNKS,
            bs->kind == TBM_BUS_FD ? "FD" : "classic");
        return EXIT_CONFIG;
    }
    if (err != TBM_OK) {
        msg("cannot build the bus node of agent %ld: %s", o->id, tbm_err_str(err));
        return is_library_config_error(err) ? EXIT_CONFIG : EXIT_LIBRARY;
    }
    return 0;
}

static void print_config(const opts_t *o, const tbm_agent_settings_t *s, const tbm_bus_settings_t *bs)
{
    char buf[MAX_STR];
    int i, n = g_agent.cache.n_motors;
    printf("# " PROG " " PROG_VERSION ": resolved configuration of agent %ld (1-based)\n", o->id);
    printf("id = %ld\n", o->id);
    format_list(buf, sizeof(buf), g_agent.cache.own_motor, g_agent.cache.n_own, 1);
    printf("motors = %s\n", buf);
    printf("bus = %s\n", o->bus);
    printf("fd = %s\n", bs->kind == TBM_BUS_FD ? "yes" : "no");
    printf("agents = %d\n", s->n_agents);
    printf("n_motors = %d\n", n);
    printf("mode = %s\n", mode_name(s->mode));
    format_list(buf, sizeof(buf), s->agent_of_motor, n, 1);
    printf("partition = %s\n", buf);
    printf("iterations = %d\n", s->max_iterations);
    printf("meas_timeout_ms = %.15g\n", (double)bs->meas_timeout_us / 1000.0);
    printf("step_timeout_ms = %.15g\n", (double)bs->step_timeout_us / 1000.0);
    printf("verbose = %s\n", o->verbose ? "yes" : "no");
    if (o->ready_file[0] != '\0') {
        printf("ready_file = %s\n", o->ready_file);
    }
    for (i = 0; i < N_SETTINGS; ++i) {
        const setting_def_t *d = &SETTINGS[i];
        const char *field = (const char *)s + d->off;
        if (strcmp(d->name, "max_iterations") == 0) {
            continue; /* printed as iterations */
        }
        if (d->type == T_DOUBLE) {
            printf("%s = %.15g\n", d->name, *(const double *)(const void *)field);
        } else if (d->type == T_LIST) {
            format_list(buf, sizeof(buf), s->block_len, s->n_blocks, 0);
            printf("%s = %s\n", d->name, buf);
        } else {
            printf("%s = %d\n", d->name, *(const int *)(const void *)field);
        }
    }
    {
        uint32_t ids[TBM_PORT_MAX_IDS];
        int k = tbm_bus_rx_ids(&g_node, ids, TBM_PORT_MAX_IDS);
        k = k < TBM_PORT_MAX_IDS ? k : TBM_PORT_MAX_IDS;
        printf("# receive identifiers:");
        for (i = 0; i < k; ++i) {
            printf(" 0x%03X", (unsigned)ids[i]);
        }
        printf("\n");
    }
}

/* ---- run ----------------------------------------------------------------------------------- */

static void on_signal(int sig)
{
    g_stop = sig;
}

static int install_signals(void)
{
    struct sigaction sa;
    memset(&sa, 0, sizeof(sa));
    sa.sa_handler = on_signal;
    sigemptyset(&sa.sa_mask);
    sa.sa_flags = 0; /* no SA_RESTART: poll() returns EINTR */
    if (sigaction(SIGINT, &sa, NULL) != 0 || sigaction(SIGTERM, &sa, NULL) != 0) {
        msg("cannot install the signal handlers: %s", strerror(errno));
        return EXIT_SYSTEM;
    }
    return 0;
}

/* Ready file: our pid, written atomically (temporary file + rename). */
static int write_ready_file(const char *path)
{
    char tmp[MAX_STR * 4 + 40];
    FILE *f;
    snprintf(tmp, sizeof(tmp), "%s.tmp.%ld", path, (long)getpid());
    f = fopen(tmp, "w");
    if (f == NULL) {
        msg("cannot write the ready file '%s': %s", tmp, strerror(errno));
        return EXIT_SYSTEM;
    }
    fprintf(f, "%ld\n", (long)getpid());
    if (fclose(f) != 0) {
        msg("cannot write the ready file '%s': %s", tmp, strerror(errno));
        (void)remove(tmp);
        return EXIT_SYSTEM;
    }
    if (rename(tmp, path) != 0) {
        msg("cannot create the ready file '%s': %s", path, strerror(errno));
        (void)remove(tmp);
        return EXIT_SYSTEM;
    }
    return 0;
}

static void port_error(const char *what)
{
    const char *hint = tbm_port_hint(&g_port);
    msg("%s %s: %s: %s%s%s", what, g_port.ifname[0] ? g_port.ifname : "(none)", tbm_port_op_str(g_port.failed_op),
        g_port.os_error ? strerror(g_port.os_error) : "failed", hint[0] ? ": " : "", hint);
}

/* 1 if the count went from total - added to total past a power of two (1, 2, 4, 8, ...): a pass
 * can add several at once, so testing total alone could stay silent forever. */
static int passed_power_of_two(unsigned long total, unsigned long added)
{
    const unsigned long before = total - added;
    return added > 0u && (total ^ before) > before;
}

/* What a pass of the node loop did, told to the user. */
static void report_pass(const opts_t *o, const tbm_node_pass_t *pass, const tbm_node_stats_t *st)
{
    int i;
    if (pass->rx == TBM_PORT_ERROR_FRAME && o->verbose) {
        msg("agent %ld: CAN error frame on %s (class 0x%08lX)", o->id, o->bus, (unsigned long)pass->error_class);
    }
    if (pass->samples_dropped > 0 && o->verbose) {
        msg("agent %ld: sample %u dropped", o->id, (unsigned)g_node.sample);
    }
    if (pass->outbox_dropped > 0) {
        msg("agent %ld: sample %u: %d frame(s) did not fit in the node's outbox and were not sent", o->id,
            (unsigned)g_node.sample, pass->outbox_dropped);
    }
    /* Every clamped value once verbose, otherwise at the powers of two (a persistent cause is not
     * allowed to flood the log). */
    if (pass->saturated > 0 && (o->verbose || passed_power_of_two(st->saturated, (unsigned long)pass->saturated))) {
        msg("agent %ld: sample %u: %d value(s) outside their DBC range sent clamped (%lu so far)", o->id,
            (unsigned)g_node.sample, pass->saturated, st->saturated);
    }
    if (pass->tx_full > 0 && (o->verbose || passed_power_of_two(g_port.tx_dropped, (unsigned long)pass->tx_full))) {
        msg("agent %ld: CAN transmit queue of %s full: %d frame(s) dropped, the last 0x%03X (%lu so far)", o->id,
            o->bus, pass->tx_full, (unsigned)pass->tx_full_id, (unsigned long)g_port.tx_dropped);
    }
    if (pass->samples_done > 0 && o->verbose) {
        char line[MAX_STR * 4];
        size_t used;
        used = (size_t)snprintf(line, sizeof(line), "agent %ld: sample %u: %u iteration(s), %s, compute %lu us, T =",
                                o->id, (unsigned)g_node.sample, (unsigned)g_node.status.iterations_used,
                                g_node.status.converged == 1u ? "converged" : "not converged",
                                (unsigned long)st->last_compute_us);
        for (i = 0; i < g_agent.cache.n_own && used < sizeof(line); ++i) {
            used += (size_t)snprintf(line + used, sizeof(line) - used, " %.1f", (double)g_node.last_setpoint_Nm[i]);
        }
        msg("%s N m", line);
    }
}

static int run(const opts_t *o)
{
    uint32_t unused;
    tbm_node_stats_t stats;
    int n_ids, rc = 0;

    /* tbm_node_open checks this too; here it gets a message with the numbers */
    n_ids = tbm_bus_rx_ids(&g_node, &unused, 0);
    if (n_ids > TBM_PORT_MAX_IDS) {
        msg("agent %ld needs %d receive identifiers, the port filters at most %d", o->id, n_ids, TBM_PORT_MAX_IDS);
        return EXIT_CONFIG;
    }
    if (tbm_node_open(&g_port, &g_node, o->bus, &stats) != TBM_PORT_OK) {
        port_error("cannot open CAN interface");
        return EXIT_CAN_OPEN;
    }
    if (o->ready_file[0] != '\0') {
        rc = write_ready_file(o->ready_file);
        if (rc != 0) {
            tbm_port_close(&g_port);
            return rc;
        }
    }
    if (o->verbose) {
        msg("agent %d of %d (%s, %s CAN) on %s: %d receive identifiers, ready", g_agent.cache.id + 1,
            g_agent.settings.n_agents, mode_name(g_agent.settings.mode),
            g_node.set.kind == TBM_BUS_FD ? "FD" : "classic", o->bus, n_ids);
    }

    /* IDLE_WAIT_US bounds every wait, so that a stop request is seen even without traffic. */
    while (!g_stop) {
        tbm_node_pass_t pass;
        const tbm_node_result_t r = tbm_node_pass(&g_port, &g_node, &stats, IDLE_WAIT_US, &pass);
        report_pass(o, &pass, &stats);
        if (r == TBM_NODE_LIBRARY) {
            msg("agent %ld: %s failed at sample %u: %s", o->id, pass.failed_call, (unsigned)g_node.sample,
                tbm_err_str(pass.err));
            rc = EXIT_LIBRARY;
            break;
        }
        if (r != TBM_NODE_OK) {
            port_error(r == TBM_NODE_PORT_SEND ? "CAN send failed on" : "CAN receive failed on");
            rc = EXIT_CAN_IO;
            break;
        }
    }

    if (o->verbose) {
        msg("agent %ld: %s; %lu samples done, %lu dropped; frames: %lu received, %lu sent, %lu dropped, %lu error "
            "frames; %lu values sent clamped",
            o->id, g_stop ? (g_stop == SIGTERM ? "SIGTERM" : "SIGINT") : "stopping", stats.samples_done,
            stats.samples_dropped, (unsigned long)g_port.rx_frames, (unsigned long)g_port.tx_frames,
            (unsigned long)g_port.tx_dropped, (unsigned long)g_port.rx_error_frames, stats.saturated);
    }
    tbm_port_close(&g_port);
    if (o->ready_file[0] != '\0') {
        (void)remove(o->ready_file);
    }
    return rc;
}

int main(int argc, char **argv)
{
    static opts_t opts;
    tbm_agent_settings_t settings;
    tbm_bus_settings_t bus;
    int i, rc;

    for (i = 1; i < argc; ++i) {
        if (strcmp(argv[i], "--help") == 0 || strcmp(argv[i], "-h") == 0) {
            usage(stdout);
            return EXIT_CLEAN;
        }
        if (strcmp(argv[i], "--version") == 0) {
            version();
            return EXIT_CLEAN;
        }
    }
    rc = configure(argc, argv, &opts, &settings, &bus);
    if (rc != 0) {
        return rc;
    }
    if (opts.print_config) {
        print_config(&opts, &settings, &bus);
        return EXIT_CLEAN;
    }
    rc = install_signals();
    if (rc != 0) {
        return rc;
    }
    return run(&opts);
}
