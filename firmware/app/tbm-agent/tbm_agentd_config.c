/* SPDX-License-Identifier: Apache-2.0 */
/* The configuration of the agent daemon: options, config file, controller settings (by name through
 * the library's settings table). See tbm_agentd_config.h. */
#define _POSIX_C_SOURCE 200809L

#include "tbm_agentd_config.h"
#include "tbm_agentd_machine.h"

#include <ctype.h>
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#define PROG TBM_AGENTD_PROG
#define MAX_STR TBM_AGENTD_MAX_STR
#define MAX_KV 1024
#define CONFIG_MAX_BYTES 65536
/* The node's timeouts that tbm_bus_init accepts, in the options' ms. */
#define TIMEOUT_MIN_MS ((double)TBM_BUS_TIMEOUT_MIN_US / 1000.0)
#define TIMEOUT_MAX_MS ((double)TBM_BUS_TIMEOUT_MAX_US / 1000.0)
#define STR_(x) #x
#define STR(x) STR_(x)

/* Value type of an option (a T_FLAG takes no value on the command line). The controller settings
 * have theirs in the settings table (tbm_setting_type_t). */
typedef enum { T_INT, T_DOUBLE, T_BOOL, T_LIST, T_STRING, T_MODE, T_FLAG } val_type_t;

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
    K_SYNC_PERIOD,
    K_SYNC_WATCHDOG,
    K_STOP_TIME,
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
    {"mode", T_MODE, "MODE", "coordination mode (below; default sequential)"},
    {"iterations", T_INT, "P",
     "p_max, coordination iterations per sample, 1.." STR(TBM_PROTO_MAX_ITERATIONS) " (= max_iterations below)"},
    {"partition", T_LIST, "LIST", "owner agent (1-based) of each motor, e.g. 1,1,2,2 (default: contiguous groups)"},
    {"meas-timeout-ms", T_DOUBLE, "MS", "SYNC -> complete measurements timeout (default: P/4, P the SYNC period)"},
    {"step-timeout-ms", T_DOUBLE, "MS", "timeout of one upstream sequence / iteration (default: P/(2 p_max M))"},
    {"sync-period-ms", T_DOUBLE, "MS", "SYNC period P of the supervisor (default: Ts; a lockstep supervisor: its longest wait)"},
    {"sync-watchdog", T_INT, "K", "no SYNC for K periods P: safe stop, setpoints ramp to 0 (default " STR(TBM_BUS_SYNC_WATCHDOG_DEFAULT) ")"},
    {"stop-time-ms", T_DOUBLE, "MS", "stop ramp from the last setpoints to 0 (default 1000)"},
    {"verbose", T_FLAG, NULL, "one line per sample on stderr (config: verbose = yes|no)"},
    {"ready-file", T_STRING, "PATH", "write PATH (our pid) once the CAN socket is open; removed at exit"},
};

/* One key = value, from the command line (file == NULL) or a config file line. */
typedef struct {
    char key[40];          /* normalised name ('_' for '-') */
    const char *value;
    const char *file;
    int line;
    int is_setting;        /* 1: a controller setting (tbm_schema_setting index), 0: an option (opt_key_t) */
    int index;
} kv_t;

/* The options as given (the settings go straight into the agent's settings). */
typedef struct {
    int have[K_COUNT_];
    long id;
    int motors[TBM_MAX_MOTORS];
    int n_motors_list;
    char bus[MAX_STR];
    int verbose;
    char ready_file[MAX_STR * 4];
    int print_config;
    int fd;
    long agents;
    long n_motors;
    tbm_mode_t mode;
    int partition[TBM_MAX_MOTORS];
    int n_partition;
    double meas_timeout_ms;
    double step_timeout_ms;
    double sync_period_ms;
    long sync_watchdog;
    double stop_time_ms;
} opts_t;

static kv_t g_kv[MAX_KV];
static int g_n_kv;
static char g_config_buf[CONFIG_MAX_BYTES + 1];

/* ---- messages ------------------------------------------------------------------------------ */

void tbm_agentd_msg(const char *fmt, ...)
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
    if (kv->file != NULL && kv->line > 0) {
        snprintf(buf, size, "%s:%d: %s", kv->file, kv->line, kv->key);
    } else if (kv->file != NULL) {
        snprintf(buf, size, "%s: %s", kv->file, kv->key);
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
    return TBM_AGENTD_EXIT_CONFIG;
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

/* The mode names, "a, b, c" (tbm_mode_str). */
static const char *mode_names(char *buf, size_t size)
{
    size_t used = 0u;
    int i;
    buf[0] = '\0';
    for (i = 0; i < (int)TBM_MODE_COUNT_ && used < size; ++i) {
        used += (size_t)snprintf(buf + used, size - used, "%s%s", i ? ", " : "", tbm_mode_str((tbm_mode_t)i));
    }
    return buf;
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

static void list_settings(FILE *out)
{
    int i;
    for (i = 0; i < TBM_SETTING_COUNT; ++i) {
        fprintf(out, "%s%s", i ? ", " : "", tbm_schema_setting(i)->name);
    }
}

/* A setting's range for people: "1..1000", ">= 0", "0 < value < 1" (hi: the upper bound meant). */
static void format_range(const tbm_setting_t *d, double hi, char *buf, size_t size)
{
    if (d->min_open || d->max_open) {
        snprintf(buf, size, "%.15g %s value %s %.15g", d->min, d->min_open ? "<" : "<=", d->max_open ? "<" : "<=", hi);
    } else if (hi >= HUGE_VAL || hi >= (double)INT_MAX) {
        snprintf(buf, size, ">= %.15g", d->min);
    } else {
        snprintf(buf, size, "%.15g..%.15g", d->min, hi);
    }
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

/* The value of setting i in s, as a config file has it. */
static void format_setting(const tbm_agent_settings_t *s, int i, char *buf, size_t size)
{
    const tbm_setting_t *d = tbm_schema_setting(i);
    double x = 0.0;
    if (d->type == TBM_SETTING_LIST) {
        const int *v = NULL;
        const int n = tbm_settings_get_list(s, i, &v);
        format_list(buf, size, v, n, 0);
    } else {
        (void)tbm_settings_get(s, i, &x);
        snprintf(buf, size, d->type == TBM_SETTING_DOUBLE ? "%.15g" : "%.0f", x);
    }
}

static kv_t *add_kv(void)
{
    if (g_n_kv >= MAX_KV) {
        tbm_agentd_msg("too many options (at most %d)", MAX_KV);
        return NULL;
    }
    memset(&g_kv[g_n_kv], 0, sizeof(g_kv[0]));
    return &g_kv[g_n_kv++];
}

/* ---- command line -------------------------------------------------------------------------- */

void tbm_agentd_config_usage(FILE *out)
{
    tbm_agent_settings_t s;
    tbm_bus_settings_t b;
    int i;

    fprintf(out,
            "usage: " PROG " --id I --motors LIST --bus IFACE [--fd] [--config FILE] [options]\n"
            "       " PROG " --machine FILE --id I --bus IFACE [options]\n"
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
            "  %-22s %s\n  %-22s %s\n  %-22s %s\n  %-22s %s\n  %-22s %s\n  %-22s %s\n  %-22s %s\n",
            "--machine FILE", "machine file (TOML, firmware/machines/*.toml): motors and their parameters, partition, "
            "Ts, bus kind, settings; an option or setting that differs from it is an error; --motors defaults to the "
            "agent's group",
            "--no-fd", "classic CAN (overrides fd = yes of a config file)",
            "--set KEY=VALUE", "a controller setting (below); repeatable",
            "--config FILE", "read options and settings from FILE (the command line wins)",
            "--print-config", "print the resolved configuration (a valid config file) and exit 0, without CAN",
            "--help", "this text",
            "--version", "program and library version");
    {
        char modes[MAX_STR];
        fprintf(out, "\ncoordination modes (--mode): %s\n", mode_names(modes, sizeof(modes)));
    }
    fprintf(out, "\ncontroller settings (--set KEY=VALUE or config lines; default, range):\n");
    /* The defaults are the settings table's (4 motors, 2 agents for the structure). */
    if (tbm_agent_settings_default(&s, 4, 2, TBM_MODE_SEQUENTIAL) == TBM_OK) {
        for (i = 0; i < TBM_SETTING_COUNT; ++i) {
            const tbm_setting_t *d = tbm_schema_setting(i);
            const tbm_setting_text_t *text = tbm_schema_setting_text(i);
            char val[MAX_STR], range[MAX_STR];
            format_setting(&s, i, val, sizeof(val));
            format_range(d, d->max, range, sizeof(range));
            if (d->bus_max < d->max) {
                size_t used = strlen(range);
                snprintf(range + used, sizeof(range) - used, ", on the bus <= %.15g", d->bus_max);
            }
            fprintf(out, "  %-22s %s (default %s%s%s; %s)\n", d->name, text->help, val, text->unit[0] ? " " : "",
                    text->unit, range);
        }
    }
    tbm_bus_settings_default(&b);
    fprintf(out,
            "\nconfig file: one 'key = value' per line ('#' starts a comment); keys are the option names\n"
            "without '--' ('-' or '_') and the controller settings, e.g.\n"
            "    agents = 2\n    partition = 1,1,2,2\n    mode = sequential\n    horizon = 300\n"
            "\nbus defaults: SYNC period P = Ts, measurement timeout P/4, step timeout P/(2 p_max M) (0 = derived: %.15g, %.15g);\n"
            "the node refuses timeouts with measurement + 2 p_max step > P; SYNC watchdog %lu periods, stop ramp %.15g ms\n"
            "\nexit codes:\n"
            "  0  clean shutdown (SIGINT or SIGTERM), --help, --version, --print-config\n"
            "  1  other system failure (installing the signal handlers, writing the ready file)\n"
            "  2  bad option or configuration\n"
            "  3  cannot open the CAN interface (the reason follows, e.g. no SocketCAN in this kernel)\n"
            "  4  CAN I/O failure at run time\n"
            "  5  library error (initialisation or run time)\n",
            (double)b.meas_timeout_us / 1000.0, (double)b.step_timeout_us / 1000.0, (unsigned long)b.sync_watchdog,
            (double)b.stop_time_us / 1000.0);
}

void tbm_agentd_config_version(FILE *out)
{
    fprintf(out, PROG " " TBM_AGENTD_VERSION " (libtbm %d.%d.%d, tbm_real_t %s, TBM_MAX_MOTORS %d, TBM_MAX_AGENTS %d)\n",
            TBM_VERSION_MAJOR, TBM_VERSION_MINOR, TBM_VERSION_PATCH, TBM_USE_DOUBLE ? "double" : "float",
            TBM_MAX_MOTORS, TBM_MAX_AGENTS);
}

/* Command line into g_kv; *config gets the last --config. */
static int parse_argv(int argc, char **argv, const char **config, const char **machine, opts_t *o)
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
            tbm_agentd_msg("unexpected argument '%s' (see --help)", a);
            return TBM_AGENTD_EXIT_CONFIG;
        }
        a += 2;
        eq = strchr(a, '=');
        len = eq != NULL ? (size_t)(eq - a) : strlen(a);
        if (len >= sizeof(name)) {
            tbm_agentd_msg("unknown option '--%.*s' (see --help)", (int)len, a);
            return TBM_AGENTD_EXIT_CONFIG;
        }
        memcpy(name, a, len);
        name[len] = '\0';
        if (eq != NULL) {
            value = eq + 1;
        }
        if (strcmp(name, "print-config") == 0 || strcmp(name, "no-fd") == 0) {
            if (value != NULL) {
                tbm_agentd_msg("option --%s takes no value", name);
                return TBM_AGENTD_EXIT_CONFIG;
            }
            if (name[0] == 'p') {
                o->print_config = 1;
                continue;
            }
            kv = add_kv();
            if (kv == NULL) {
                return TBM_AGENTD_EXIT_CONFIG;
            }
            normalise("fd", 2u, kv->key, sizeof(kv->key));
            kv->value = "0";
            kv->index = K_FD;
            continue;
        }
        k = find_option(name);
        if (k < 0 && strcmp(name, "config") != 0 && strcmp(name, "set") != 0 && strcmp(name, "machine") != 0) {
            tbm_agentd_msg("unknown option '--%s' (see --help)", name);
            return TBM_AGENTD_EXIT_CONFIG;
        }
        if (k >= 0 && OPTIONS[k].type == T_FLAG) {
            if (value != NULL) {
                tbm_agentd_msg("option --%s takes no value", name);
                return TBM_AGENTD_EXIT_CONFIG;
            }
            value = "1";
        } else if (value == NULL) {
            if (i + 1 >= argc) {
                tbm_agentd_msg("option --%s needs a value (see --help)", name);
                return TBM_AGENTD_EXIT_CONFIG;
            }
            value = argv[++i];
        }
        if (strcmp(name, "config") == 0) {
            *config = value;
            continue;
        }
        if (strcmp(name, "machine") == 0) {
            *machine = value;
            continue;
        }
        kv = add_kv();
        if (kv == NULL) {
            return TBM_AGENTD_EXIT_CONFIG;
        }
        kv->value = value;
        if (strcmp(name, "set") == 0) {
            const char *e = strchr(value, '=');
            int s;
            if (e == NULL || e == value) {
                tbm_agentd_msg("--set %s: expected KEY=VALUE", value);
                return TBM_AGENTD_EXIT_CONFIG;
            }
            normalise(value, (size_t)(e - value), kv->key, sizeof(kv->key));
            s = tbm_settings_find(kv->key);
            if (s < 0) {
                fprintf(stderr, PROG ": --set: unknown setting '%.*s' (settings: ", (int)(e - value), value);
                list_settings(stderr);
                fprintf(stderr, ")\n");
                return TBM_AGENTD_EXIT_CONFIG;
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

char *tbm_agentd_trim(char *s)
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
    int fd;
    struct stat st;

    /* O_NONBLOCK: opening a FIFO without a writer would block for ever; the fstat of what was
     * opened (not a stat before it, which a rename could race) then refuses all but a regular
     * file (a FIFO, a device, a directory). */
    fd = open(path, O_RDONLY | O_NONBLOCK | O_NOCTTY);
    if (fd < 0) {
        tbm_agentd_msg("cannot read config file '%s': %s", path, strerror(errno));
        return TBM_AGENTD_EXIT_CONFIG;
    }
    if (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
        tbm_agentd_msg("config file '%s' is not a regular file", path);
        close(fd);
        return TBM_AGENTD_EXIT_CONFIG;
    }
    f = fdopen(fd, "r");
    if (f == NULL) {
        tbm_agentd_msg("cannot read config file '%s': %s", path, strerror(errno));
        close(fd);
        return TBM_AGENTD_EXIT_CONFIG;
    }
    n = fread(g_config_buf, 1u, CONFIG_MAX_BYTES + 1u, f);
    if (ferror(f)) {
        tbm_agentd_msg("cannot read config file '%s': %s", path, strerror(errno));
        fclose(f);
        return TBM_AGENTD_EXIT_CONFIG;
    }
    fclose(f);
    if (n > CONFIG_MAX_BYTES) {
        tbm_agentd_msg("config file '%s' is larger than %d bytes", path, CONFIG_MAX_BYTES);
        return TBM_AGENTD_EXIT_CONFIG;
    }
    g_config_buf[n] = '\0';
    if (memchr(g_config_buf, '\0', n) != NULL) {
        tbm_agentd_msg("%s: not a text file", path);
        return TBM_AGENTD_EXIT_CONFIG;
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
        key = tbm_agentd_trim(line);
        line = next;
        if (*key == '\0') {
            continue;
        }
        eq = strchr(key, '=');
        if (eq == NULL) {
            tbm_agentd_msg("%s:%d: expected 'key = value', got '%s'", path, lineno, key);
            return TBM_AGENTD_EXIT_CONFIG;
        }
        *eq = '\0';
        value = tbm_agentd_trim(eq + 1);
        key = tbm_agentd_trim(key);
        if (*key == '\0') {
            tbm_agentd_msg("%s:%d: expected 'key = value' (no key before '=')", path, lineno);
            return TBM_AGENTD_EXIT_CONFIG;
        }
        k = find_option(key);
        s = k < 0 ? tbm_settings_find(key) : -1;
        if (k < 0 && s < 0) {
            fprintf(stderr, PROG ": %s:%d: unknown key '%s' (options: ", path, lineno, key);
            for (k = 0; k < (int)K_COUNT_; ++k) {
                fprintf(stderr, "%s, ", OPTIONS[k].name);
            }
            fprintf(stderr, "settings: ");
            list_settings(stderr);
            fprintf(stderr, ")\n");
            return TBM_AGENTD_EXIT_CONFIG;
        }
        kv = add_kv();
        if (kv == NULL) {
            return TBM_AGENTD_EXIT_CONFIG;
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
    case K_SYNC_WATCHDOG:
        if (!parse_long(v, &l)) {
            return bad(kv, "not an integer: '%s'", v);
        }
        if (kv->index == K_SYNC_WATCHDOG) {
            if (l < 1 || l > (long)TBM_BUS_SYNC_WATCHDOG_MAX) {
                return bad(kv, "%ld SYNC periods: need 1..%ld", l, (long)TBM_BUS_SYNC_WATCHDOG_MAX);
            }
            o->sync_watchdog = l;
        } else if (kv->index == K_ID) {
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
            char modes[MAX_STR];
            return bad(kv, "unknown mode '%s' (%s)", v, mode_names(modes, sizeof(modes)));
        }
        break;
    case K_MEAS_TIMEOUT:
    case K_STEP_TIMEOUT:
    case K_SYNC_PERIOD:
    case K_STOP_TIME:
        if (!parse_double(v, &d)) {
            return bad(kv, "not a number: '%s'", v);
        }
        if (!(d >= TIMEOUT_MIN_MS && d <= TIMEOUT_MAX_MS)) {
            return bad(kv, "%g ms: need %g..%g ms", d, TIMEOUT_MIN_MS, TIMEOUT_MAX_MS);
        }
        if (kv->index == K_MEAS_TIMEOUT) {
            o->meas_timeout_ms = d;
        } else if (kv->index == K_STEP_TIMEOUT) {
            o->step_timeout_ms = d;
        } else if (kv->index == K_SYNC_PERIOD) {
            o->sync_period_ms = d;
        } else {
            o->stop_time_ms = d;
        }
        break;
    case K_COUNT_:
    default:
        return bad(kv, "internal error: unknown option");
    }
    o->have[kv->index] = 1;
    return 0;
}

/* Why value x of setting d was refused, as a message (range: [min, hi]). */
static int out_of_range(const kv_t *kv, const tbm_setting_t *d, double x, double hi, const char *where_)
{
    char range[MAX_STR];
    format_range(d, hi, range, sizeof(range));
    if (d->min_open || d->max_open || hi >= HUGE_VAL || hi >= (double)INT_MAX) {
        return bad(kv, "%.15g is out of range (need %s)%s", x, range, where_);
    }
    return bad(kv, "%.15g is out of range %s%s", x, range, where_);
}

/* Parse kv's text as setting `index` and set it through the library (tbm_settings_set), which owns
 * the ranges; this daemon runs a bus node, so the bus's bounds apply too. */
static int apply_setting(tbm_agent_settings_t *s, const kv_t *kv, int index)
{
    const tbm_setting_t *d = tbm_schema_setting(index);
    const char *v = kv->value;
    const char *why = NULL;
    int list[TBM_MAX_BLOCKS]; /* the entries of a LIST setting: block_len has at most TBM_MAX_BLOCKS */
    long l;
    double x = 0.0;
    int b, count;

    if (d == NULL) {
        return bad(kv, "internal error: unknown setting");
    }
    switch (d->type) {
    case TBM_SETTING_LIST: {
        const long lo = (long)d->min;
        const long hi = d->max < (double)INT_MAX ? (long)d->max : (long)INT_MAX;
        const int max = d->max_count < (int)(sizeof(list) / sizeof(list[0])) ? d->max_count
                                                                              : (int)(sizeof(list) / sizeof(list[0]));
        count = parse_list(v, lo, hi, list, max, &why);
        if (count < 0) {
            const char *unit = tbm_schema_setting_text(index)->unit;
            return bad(kv, "%s: '%s' (1..%d values of %ld..%ld%s%s)", why, v, d->max_count, lo, hi, unit[0] ? " " : "",
                       unit);
        }
        if (tbm_settings_set_list(s, index, list, count) != TBM_OK) {
            return bad(kv, "rejected by the library: '%s'", v);
        }
        return 0;
    }
    case TBM_SETTING_INT:
        if (!parse_long(v, &l)) {
            return bad(kv, "not an integer: '%s'", v);
        }
        x = (double)l;
        break;
    case TBM_SETTING_DOUBLE:
        if (!parse_double(v, &x)) {
            return bad(kv, "not a number: '%s'", v);
        }
        break;
    case TBM_SETTING_BOOL:
        if (!parse_bool(v, &b)) {
            return bad(kv, "expected yes/no (1/0, true/false, on/off): '%s'", v);
        }
        x = (double)b;
        break;
    case TBM_SETTING_TYPE_COUNT_:
    default:
        return bad(kv, "internal error: bad setting type");
    }
    if (tbm_settings_set(s, index, x) != TBM_OK) {
        return out_of_range(kv, d, x, d->max, "");
    }
    if (x > d->bus_max) {
        return out_of_range(kv, d, x, d->bus_max, " on the bus");
    }
    return 0;
}

/* ---- machine file --------------------------------------------------------------------------- */

/* The last command-line or config-file entry of option k (for messages), NULL if none. */
static const kv_t *last_option(int k)
{
    int i;
    for (i = g_n_kv - 1; i >= 0; --i) {
        if (!g_kv[i].is_setting && g_kv[i].index == k) {
            return &g_kv[i];
        }
    }
    return NULL;
}

static int conflict(int k, const tbm_agentd_machine_t *m, const char *file_value)
{
    const kv_t *kv = last_option(k);
    static const kv_t none; /* not reached: o->have[k] means an entry exists */
    return bad(kv != NULL ? kv : &none, "%s conflicts with the machine file %s (%s); leave it out, or change the file",
               kv != NULL ? kv->value : "", m->path, file_value);
}

/* The structure options from the machine file; one given otherwise must agree with it. */
static int machine_structure(opts_t *o, const tbm_agentd_machine_t *m)
{
    char buf[MAX_STR * 2];
    int i;
    if (o->have[K_N_MOTORS] && o->n_motors != m->n_motors) {
        snprintf(buf, sizeof(buf), "motors = %d", m->n_motors);
        return conflict(K_N_MOTORS, m, buf);
    }
    if (o->have[K_AGENTS] && o->agents != m->n_agents) {
        snprintf(buf, sizeof(buf), "agents = %d", m->n_agents);
        return conflict(K_AGENTS, m, buf);
    }
    if (o->have[K_MODE] && o->mode != m->mode) {
        snprintf(buf, sizeof(buf), "coordination = %s", tbm_mode_str(m->mode));
        return conflict(K_MODE, m, buf);
    }
    if (o->have[K_FD] && o->fd != (m->bus_kind == TBM_BUS_FD)) {
        snprintf(buf, sizeof(buf), "kind = %s", m->bus_kind == TBM_BUS_FD ? "fd" : "classic");
        return conflict(K_FD, m, buf);
    }
    if (o->have[K_PARTITION]) {
        int same = o->n_partition == m->n_motors;
        for (i = 0; same && i < m->n_motors; ++i) {
            same = o->partition[i] == m->agent_of_motor[i] + 1;
        }
        if (!same) {
            char list[MAX_STR];
            format_list(list, sizeof(list), m->agent_of_motor, m->n_motors, 1);
            snprintf(buf, sizeof(buf), "agent_of_motor = %s", list);
            return conflict(K_PARTITION, m, buf);
        }
    }
    o->have[K_N_MOTORS] = o->have[K_AGENTS] = o->have[K_MODE] = o->have[K_PARTITION] = 1;
    o->n_motors = m->n_motors;
    o->agents = m->n_agents;
    o->mode = m->mode;
    o->fd = m->bus_kind == TBM_BUS_FD;
    o->n_partition = m->n_motors;
    for (i = 0; i < m->n_motors; ++i) {
        o->partition[i] = m->agent_of_motor[i] + 1;
    }
    return 0;
}

/* The machine file's settings: Ts_s, iterations and its [controller] settings, with its lines. */
static int machine_settings(tbm_agent_settings_t *s, const tbm_agentd_machine_t *m)
{
    char num[64];
    kv_t kv;
    int i, rc;
    memset(&kv, 0, sizeof(kv));
    kv.file = m->path;
    kv.is_setting = 1;
    snprintf(kv.key, sizeof(kv.key), "Ts_s");
    snprintf(num, sizeof(num), "%.17g", m->Ts_s);
    kv.value = num;
    kv.line = m->line_Ts_s;
    rc = apply_setting(s, &kv, tbm_settings_find("Ts_s"));
    if (rc != 0) {
        return rc;
    }
    snprintf(kv.key, sizeof(kv.key), "iterations");
    snprintf(num, sizeof(num), "%d", m->iterations);
    kv.line = m->line_iterations;
    rc = apply_setting(s, &kv, tbm_settings_find("max_iterations"));
    for (i = 0; rc == 0 && i < m->n_settings; ++i) {
        snprintf(kv.key, sizeof(kv.key), "%s", tbm_schema_setting(m->settings[i].index)->name);
        kv.value = m->settings[i].value;
        kv.line = m->settings[i].line;
        rc = apply_setting(s, &kv, m->settings[i].index);
    }
    return rc;
}

/* 1 if setting index has the same value in a and b. */
static int same_setting(const tbm_agent_settings_t *a, const tbm_agent_settings_t *b, int index)
{
    if (tbm_schema_setting(index)->type == TBM_SETTING_LIST) {
        const int *va = NULL, *vb = NULL;
        const int na = tbm_settings_get_list(a, index, &va);
        const int nb = tbm_settings_get_list(b, index, &vb);
        return na == nb && (na <= 0 || memcmp(va, vb, (size_t)na * sizeof(int)) == 0);
    } else {
        double xa = 0.0, xb = 0.0;
        (void)tbm_settings_get(a, index, &xa);
        (void)tbm_settings_get(b, index, &xb);
        return xa == xb;
    }
}

int tbm_agentd_config_error(tbm_err_t e)
{
    return e == TBM_ERR_SIZE || e == TBM_ERR_PARAM || e == TBM_ERR_SAMPLE_TIME || e == TBM_ERR_HORIZON ||
           e == TBM_ERR_PARTITION || e == TBM_ERR_WEIGHT || e == TBM_ERR_LIMITS || e == TBM_ERR_MODE ||
           e == TBM_ERR_SETTING || e == TBM_ERR_TIMING;
}

int tbm_agentd_config_parse(int argc, char **argv, tbm_agentd_config_t *cfg)
{
    static opts_t opts;
    opts_t *o = &opts;
    tbm_agent_settings_t *s = &cfg->settings;
    tbm_bus_settings_t *bs = &cfg->bus_settings;
    const char *config = NULL;
    const char *machine = NULL;
    static tbm_agentd_machine_t mach;
    tbm_err_t err;
    int rc, i, n, M, sum;
    int owned[TBM_MAX_MOTORS];
    int n_owned = 0;
    int seen[TBM_MAX_MOTORS];

    memset(cfg, 0, sizeof(*cfg));
    memset(o, 0, sizeof(*o));
    g_n_kv = 0;
    o->mode = TBM_MODE_SEQUENTIAL;
    rc = parse_argv(argc, argv, &config, &machine, o);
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
            tbm_agentd_msg("too many options (at most %d)", MAX_KV);
            return TBM_AGENTD_EXIT_CONFIG;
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

    if (machine != NULL) {
        rc = tbm_agentd_machine_load(machine, &mach);
        if (rc == 0) {
            rc = machine_structure(o, &mach);
        }
        if (rc != 0) {
            return rc;
        }
    }

    /* Structure: motors, agents, mode, partition. */
    if (o->have[K_N_MOTORS]) {
        n = (int)o->n_motors;
        if (o->have[K_PARTITION] && o->n_partition != n) {
            tbm_agentd_msg("--partition has %d entries but there are %d motors (--n-motors)", o->n_partition, n);
            return TBM_AGENTD_EXIT_CONFIG;
        }
    } else {
        n = o->have[K_PARTITION] ? o->n_partition : 4;
    }
    if (o->mode == TBM_MODE_CENTRALIZED) {
        if (o->have[K_AGENTS] && o->agents != 1) {
            tbm_agentd_msg("mode centralized runs one agent that owns every motor: use --agents 1 (or leave it out), not %ld",
                o->agents);
            return TBM_AGENTD_EXIT_CONFIG;
        }
        M = 1;
    } else {
        M = o->have[K_AGENTS] ? (int)o->agents : 2;
    }
    if (M > n) {
        tbm_agentd_msg("%d agents for %d motors: every agent needs at least one motor", M, n);
        return TBM_AGENTD_EXIT_CONFIG;
    }
    if (!o->have[K_ID]) {
        tbm_agentd_msg("missing --id (this agent, 1..%d)", M);
        return TBM_AGENTD_EXIT_CONFIG;
    }
    if (o->id > M) {
        tbm_agentd_msg("--id %ld: there are %d agents (ids 1..%d)", o->id, M, M);
        return TBM_AGENTD_EXIT_CONFIG;
    }
    if (!o->have[K_BUS] && !o->print_config) {
        tbm_agentd_msg("missing --bus (the CAN interface, e.g. --bus vcan0)");
        return TBM_AGENTD_EXIT_CONFIG;
    }
    err = tbm_agent_settings_default(s, n, M, o->mode);
    if (err != TBM_OK) {
        tbm_agentd_msg("cannot build the default settings for %d motors, %d agents: %s", n, M, tbm_err_str(err));
        return tbm_agentd_config_error(err) ? TBM_AGENTD_EXIT_CONFIG : TBM_AGENTD_EXIT_LIBRARY;
    }
    if (o->have[K_PARTITION]) {
        int count[TBM_MAX_AGENTS];
        memset(count, 0, sizeof(count));
        for (i = 0; i < n; ++i) {
            if (o->partition[i] > M) {
                tbm_agentd_msg("--partition: motor %d is owned by agent %d, but there are %d agents", i + 1, o->partition[i], M);
                return TBM_AGENTD_EXIT_CONFIG;
            }
            count[o->partition[i] - 1]++;
            s->agent_of_motor[i] = o->partition[i] - 1;
        }
        for (i = 0; i < M; ++i) {
            if (count[i] == 0) {
                tbm_agentd_msg("--partition: agent %d owns no motor (every agent needs at least one)", i + 1);
                return TBM_AGENTD_EXIT_CONFIG;
            }
        }
    }
    for (i = 0; i < n; ++i) {
        if (s->agent_of_motor[i] == (int)o->id - 1) {
            owned[n_owned++] = i;
        }
    }
    if (!o->have[K_MOTORS] && machine != NULL) {
        /* the machine file's partition says which motors agent id drives */
        for (i = 0; i < n_owned; ++i) {
            o->motors[i] = owned[i] + 1;
        }
        o->n_motors_list = n_owned;
        o->have[K_MOTORS] = 1;
    }
    if (!o->have[K_MOTORS]) {
        char g[MAX_STR];
        format_list(g, sizeof(g), owned, n_owned, 1);
        tbm_agentd_msg("missing --motors (the motors agent %ld drives; with this partition: --motors %s)", o->id, g);
        return TBM_AGENTD_EXIT_CONFIG;
    }
    memset(seen, 0, sizeof(seen));
    {
        int match = o->n_motors_list == n_owned;
        for (i = 0; i < o->n_motors_list; ++i) {
            const int m = o->motors[i] - 1;
            if (m >= n) {
                tbm_agentd_msg("--motors: motor %d does not exist (there are %d motors)", m + 1, n);
                return TBM_AGENTD_EXIT_CONFIG;
            }
            if (seen[m]) {
                tbm_agentd_msg("--motors: motor %d is listed twice", m + 1);
                return TBM_AGENTD_EXIT_CONFIG;
            }
            if (i > 0 && o->motors[i] < o->motors[i - 1]) {
                /* the SETPOINT frame carries the own motors ascending: another order would be a
                 * silent permutation of what the operator meant */
                tbm_agentd_msg("--motors: list the motors in ascending order (motor %d after motor %d)",
                               o->motors[i], o->motors[i - 1]);
                return TBM_AGENTD_EXIT_CONFIG;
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
            tbm_agentd_msg("--motors %s does not match the partition %s: agent %ld owns motors %s", got, part, o->id, want);
            return TBM_AGENTD_EXIT_CONFIG;
        }
    }

    /* Controller settings: the machine file's, then in order the config file's and the command
     * line's (with a machine file: checks that they change nothing). */
    if (machine != NULL) {
        rc = machine_settings(s, &mach);
        if (rc != 0) {
            return rc;
        }
    }
    for (i = 0; i < g_n_kv; ++i) {
        const int index = g_kv[i].is_setting ? g_kv[i].index
                          : g_kv[i].index == K_ITERATIONS ? tbm_settings_find("max_iterations") : -1;
        if (index < 0) {
            continue;
        }
        if (machine != NULL) {
            tbm_agent_settings_t tmp = *s;
            rc = apply_setting(&tmp, &g_kv[i], index);
            if (rc == 0 && !same_setting(&tmp, s, index)) {
                char now[MAX_STR];
                format_setting(s, index, now, sizeof(now));
                rc = bad(&g_kv[i], "%s conflicts with the machine file %s (%s = %s); leave it out, or change the file",
                         g_kv[i].value, mach.path, tbm_schema_setting(index)->name, now);
            }
        } else {
            rc = apply_setting(s, &g_kv[i], index);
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
        tbm_agentd_msg("the input blocks %s span %d samples, more than the horizon %d: set block_len too", bl, sum, s->horizon);
        return TBM_AGENTD_EXIT_CONFIG;
    }
    if (n_owned * s->n_blocks > TBM_MAX_NZ) {
        tbm_agentd_msg("agent %ld has %d motors x %d blocks = %d QP variables, more than TBM_MAX_NZ = %d of this build", o->id,
            n_owned, s->n_blocks, n_owned * s->n_blocks, TBM_MAX_NZ);
        return TBM_AGENTD_EXIT_CONFIG;
    }
    err = tbm_agent_settings_check(s, n);
    if (err != TBM_OK) {
        tbm_agentd_msg("configuration rejected by the library: %s", tbm_err_str(err));
        return tbm_agentd_config_error(err) ? TBM_AGENTD_EXIT_CONFIG : TBM_AGENTD_EXIT_LIBRARY;
    }

    for (i = 0; i < TBM_MAX_MOTORS; ++i) {
        cfg->T_N_Nm[i] = machine != NULL ? mach.T_N_Nm[i] : TBM_SUPERV_T_N_DEFAULT_NM;
    }
    if (machine != NULL) {
        cfg->params = mach.params;
        snprintf(cfg->machine, sizeof(cfg->machine), "%s", mach.path);
        snprintf(cfg->machine_name, sizeof(cfg->machine_name), "%s", mach.name);
        cfg->bitrate = mach.bitrate;
        cfg->data_bitrate = mach.data_bitrate;
    } else {
        err = tbm_params_default(&cfg->params, n);
        if (err != TBM_OK) {
            tbm_agentd_msg("cannot build the default parameters for %d motors: %s", n, tbm_err_str(err));
            return TBM_AGENTD_EXIT_LIBRARY;
        }
    }
    tbm_bus_settings_default(bs);
    bs->kind = o->fd ? TBM_BUS_FD : TBM_BUS_CLASSIC;
    if (o->have[K_MEAS_TIMEOUT]) {
        bs->meas_timeout_us = (uint32_t)lround(o->meas_timeout_ms * 1000.0);
    }
    if (o->have[K_STEP_TIMEOUT]) {
        bs->step_timeout_us = (uint32_t)lround(o->step_timeout_ms * 1000.0);
    }
    if (o->have[K_SYNC_PERIOD]) {
        bs->sync_period_us = (uint32_t)lround(o->sync_period_ms * 1000.0);
    }
    if (o->have[K_SYNC_WATCHDOG]) {
        bs->sync_watchdog = (uint32_t)o->sync_watchdog;
    }
    if (o->have[K_STOP_TIME]) {
        bs->stop_time_us = (uint32_t)lround(o->stop_time_ms * 1000.0);
    }

    cfg->id = o->id;
    cfg->n_motors = n;
    memcpy(cfg->motors, o->motors, sizeof(cfg->motors));
    cfg->n_motors_list = o->n_motors_list;
    memcpy(cfg->bus, o->bus, sizeof(cfg->bus)); /* same sizes, NUL-terminated by apply_option */
    cfg->verbose = o->verbose;
    memcpy(cfg->ready_file, o->ready_file, sizeof(cfg->ready_file));
    cfg->print_config = o->print_config;
    return 0;
}

void tbm_agentd_config_print(FILE *out, const tbm_agentd_config_t *cfg, const tbm_agent_info_t *info,
                             const uint32_t *rx_ids, int n_ids)
{
    const tbm_agent_settings_t *s = &cfg->settings;
    const tbm_bus_settings_t *bs = &cfg->bus_settings;
    const int p_max = tbm_settings_find("max_iterations");
    char buf[MAX_STR];
    int i, n = info->n_motors;
    fprintf(out, "# " PROG " " TBM_AGENTD_VERSION ": resolved configuration of agent %ld (1-based)\n", cfg->id);
    fprintf(out, "id = %ld\n", cfg->id);
    format_list(buf, sizeof(buf), info->own_motor, info->n_own, 1);
    fprintf(out, "motors = %s\n", buf);
    if (cfg->bus[0] != '\0') {
        fprintf(out, "bus = %s\n", cfg->bus);
    } else {
        fprintf(out, "# bus = (not given)\n");
    }
    fprintf(out, "fd = %s\n", bs->kind == TBM_BUS_FD ? "yes" : "no");
    fprintf(out, "agents = %d\n", s->n_agents);
    fprintf(out, "n_motors = %d\n", n);
    fprintf(out, "mode = %s\n", tbm_mode_str(s->mode));
    format_list(buf, sizeof(buf), s->agent_of_motor, n, 1);
    fprintf(out, "partition = %s\n", buf);
    format_setting(s, p_max, buf, sizeof(buf));
    fprintf(out, "iterations = %s\n", buf);
    fprintf(out, "meas_timeout_ms = %.15g\n", (double)bs->meas_timeout_us / 1000.0);
    fprintf(out, "step_timeout_ms = %.15g\n", (double)bs->step_timeout_us / 1000.0);
    fprintf(out, "sync_period_ms = %.15g\n", (double)bs->sync_period_us / 1000.0);
    fprintf(out, "sync_watchdog = %lu\n", (unsigned long)bs->sync_watchdog);
    fprintf(out, "stop_time_ms = %.15g\n", (double)bs->stop_time_us / 1000.0);
    fprintf(out, "verbose = %s\n", cfg->verbose ? "yes" : "no");
    if (cfg->ready_file[0] != '\0') {
        fprintf(out, "ready_file = %s\n", cfg->ready_file);
    }
    for (i = 0; i < TBM_SETTING_COUNT; ++i) {
        if (i == p_max) {
            continue; /* printed as iterations */
        }
        format_setting(s, i, buf, sizeof(buf));
        fprintf(out, "%s = %s\n", tbm_schema_setting(i)->name, buf);
    }
    {
        uint32_t hash = 0u;
        if (tbm_agent_config_hash(&cfg->params, s, &hash) == TBM_OK) {
            fprintf(out, "# config_hash = 0x%08lX (tbm_agent_config_hash of the parameters and settings)\n",
                    (unsigned long)hash);
        }
    }
    if (cfg->machine[0] != '\0') {
        fprintf(out, "# machine = %s (\"%s\"; the drive's parameters are from it; bus bit rates %ld, %ld bit/s)\n",
                cfg->machine, cfg->machine_name, cfg->bitrate, cfg->data_bitrate);
    }
    fprintf(out, "# receive identifiers:");
    for (i = 0; i < n_ids; ++i) {
        fprintf(out, " 0x%03X", (unsigned)rx_ids[i]);
    }
    fprintf(out, "\n");
}
