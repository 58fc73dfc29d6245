/* SPDX-License-Identifier: Apache-2.0 */
/* The machine file of the agent daemon: a TOML subset, the keys of hil/src/tbmhil/control/machine.py.
 * See tbm_agentd_machine.h. */
#define _POSIX_C_SOURCE 200809L

#include "tbm_agentd_machine.h"

#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "tbm/tbm_bus.h"
#include "tbm_agentd_config.h"

#define MACHINE_MAX_BYTES 65536
#define MAX_ENTRIES 512
#define MAX_ARRAY 64
#define KEY_MAX 40

typedef enum { V_STRING, V_INT, V_FLOAT, V_BOOL, V_ARRAY } value_kind_t;

/* The tables machine.py knows; [[motors]] is the only array of tables. */
typedef enum { TAB_NONE, TAB_MACHINE, TAB_DRIVE, TAB_MOTOR, TAB_MOTORS, TAB_PARTITION, TAB_BUS, TAB_CONTROLLER, TAB_COUNT_ } table_t;
static const char *const TABLE_NAMES[TAB_COUNT_] = {"", "machine", "drive", "motor", "motors", "partition", "bus", "controller"};

/* One key = value of the file. */
typedef struct {
    table_t table;
    int element;                     /* [[motors]]: which element, 0-based; else 0 */
    char key[KEY_MAX];
    int line;
    value_kind_t kind;
    char text[TBM_AGENTD_MACHINE_STR]; /* V_STRING: the string; else the value as written */
    double number;                   /* V_INT, V_FLOAT, V_BOOL (0/1) */
    long array[MAX_ARRAY];           /* V_ARRAY */
    int n_array;
} entry_t;

static char g_buf[MACHINE_MAX_BYTES + 1];
static entry_t g_entries[MAX_ENTRIES];
static int g_n_entries;

static int fail(const char *path, int line, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
static int fail(const char *path, int line, const char *fmt, ...)
{
    va_list ap;
    if (line > 0) {
        fprintf(stderr, TBM_AGENTD_PROG ": %s:%d: ", path, line);
    } else {
        fprintf(stderr, TBM_AGENTD_PROG ": %s: ", path);
    }
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fputc('\n', stderr);
    return TBM_AGENTD_EXIT_CONFIG;
}

/* ---- lexing -------------------------------------------------------------------------------- */


/* Cut a '#' comment that is not inside a string. */
static void cut_comment(char *s)
{
    int in_string = 0;
    for (; *s != '\0'; ++s) {
        if (*s == '"') {
            in_string = !in_string;
        } else if (*s == '#' && !in_string) {
            *s = '\0';
            return;
        }
    }
}

static int bare_key(const char *s)
{
    if (*s == '\0') {
        return 0;
    }
    for (; *s != '\0'; ++s) {
        if (!isalnum((unsigned char)*s) && *s != '_' && *s != '-') {
            return 0;
        }
    }
    return 1;
}

/* A TOML number: decimal integer or float, '_' between digits allowed; *is_int set for integers. */
static int parse_number(const char *s, double *out, int *is_int)
{
    char clean[64];
    size_t n = 0u;
    const char *p;
    char *end;
    int digits = 0;
    *is_int = 1;
    for (p = s; *p != '\0'; ++p) {
        if (*p == '_') {
            if (p == s || !isdigit((unsigned char)p[-1]) || !isdigit((unsigned char)p[1])) {
                return 0;
            }
            continue;
        }
        if (n + 1u >= sizeof(clean)) {
            return 0;
        }
        if (isdigit((unsigned char)*p)) {
            ++digits;
        } else if (*p == '.' || *p == 'e' || *p == 'E') {
            *is_int = 0;
        } else if (*p != '+' && *p != '-') {
            return 0;
        }
        clean[n++] = *p;
    }
    clean[n] = '\0';
    if (digits == 0) {
        return 0;
    }
    errno = 0;
    *out = strtod(clean, &end);
    if (errno != 0 || *end != '\0' || !isfinite(*out)) {
        return 0;
    }
    if (*is_int && (fabs(*out) > 2147483647.0)) {
        return 0;
    }
    return 1;
}

/* The value text v (trimmed) into e; 0 with *why on a value this subset does not take. */
static int parse_value(char *v, entry_t *e, const char **why)
{
    int is_int = 0;
    snprintf(e->text, sizeof(e->text), "%s", v);
    if (*v == '"') {
        const size_t len = strlen(v);
        if (len < 2u || v[len - 1u] != '"') {
            *why = "unterminated string";
            return 0;
        }
        if (memchr(v + 1, '"', len - 2u) != NULL || memchr(v + 1, '\\', len - 2u) != NULL) {
            *why = "strings with quotes or escapes are not supported here";
            return 0;
        }
        if (len - 2u >= sizeof(e->text)) {
            *why = "string too long";
            return 0;
        }
        memcpy(e->text, v + 1, len - 2u);
        e->text[len - 2u] = '\0';
        e->kind = V_STRING;
        return 1;
    }
    if (strcmp(v, "true") == 0 || strcmp(v, "false") == 0) {
        e->kind = V_BOOL;
        e->number = v[0] == 't' ? 1.0 : 0.0;
        return 1;
    }
    if (*v == '[') {
        char *p = v + 1;
        const size_t len = strlen(v);
        if (v[len - 1u] != ']') {
            *why = "an array must end with ']'";
            return 0;
        }
        v[len - 1u] = '\0';
        e->kind = V_ARRAY;
        e->n_array = 0;
        p = tbm_agentd_trim(p);
        while (*p != '\0') {
            char *comma = strchr(p, ',');
            char *item;
            double x;
            if (comma != NULL) {
                *comma = '\0';
            }
            item = tbm_agentd_trim(p);
            if (*item == '\0') {
                if (comma == NULL) {
                    break; /* a trailing comma */
                }
                *why = "an empty array entry";
                return 0;
            }
            if (!parse_number(item, &x, &is_int) || !is_int) {
                *why = "arrays of integers only";
                return 0;
            }
            if (e->n_array >= MAX_ARRAY) {
                *why = "array too long";
                return 0;
            }
            e->array[e->n_array++] = (long)x;
            if (comma == NULL) {
                break;
            }
            p = comma + 1;
        }
        return 1;
    }
    if (!parse_number(v, &e->number, &is_int)) {
        *why = "expected a number, true/false, a \"string\" or an array of integers";
        return 0;
    }
    e->kind = is_int ? V_INT : V_FLOAT;
    return 1;
}

/* The file into g_entries. */
static int lex(const char *path)
{
    FILE *f = fopen(path, "r");
    size_t n;
    char *line, *next;
    int lineno = 0, i;
    table_t table = TAB_NONE;
    int seen_table[TAB_COUNT_];
    int element = -1;

    if (f == NULL) {
        return fail(path, 0, "cannot read the machine file: %s", strerror(errno));
    }
    n = fread(g_buf, 1u, MACHINE_MAX_BYTES + 1u, f);
    if (ferror(f)) {
        fclose(f);
        return fail(path, 0, "cannot read the machine file: %s", strerror(errno));
    }
    fclose(f);
    if (n > MACHINE_MAX_BYTES) {
        return fail(path, 0, "larger than %d bytes", MACHINE_MAX_BYTES);
    }
    g_buf[n] = '\0';
    if (memchr(g_buf, '\0', n) != NULL) {
        return fail(path, 0, "not a text file");
    }
    memset(seen_table, 0, sizeof(seen_table));
    g_n_entries = 0;
    for (line = g_buf; line != NULL; line = next) {
        char *s, *eq, *key, *value;
        entry_t *e;
        const char *why = NULL;
        int start;
        next = strchr(line, '\n');
        if (next != NULL) {
            *next++ = '\0';
        }
        ++lineno;
        start = lineno;
        cut_comment(line);
        s = tbm_agentd_trim(line);
        if (*s == '\0') {
            continue;
        }
        if (s[0] == '[') {
            const int array = s[1] == '[';
            const size_t len = strlen(s);
            char name[KEY_MAX];
            size_t name_len;
            const char *tname;
            table_t t = TAB_NONE;
            if ((array && (len < 4u || s[len - 1u] != ']' || s[len - 2u] != ']')) || (!array && s[len - 1u] != ']')) {
                return fail(path, lineno, "expected a table header [name] or [[name]], got '%s'", s);
            }
            name_len = len - (array ? 4u : 2u);
            if (name_len == 0u || name_len >= sizeof(name)) {
                return fail(path, lineno, "bad table name in '%s'", s);
            }
            memcpy(name, s + (array ? 2 : 1), name_len);
            name[name_len] = '\0';
            tname = tbm_agentd_trim(name);
            for (i = 1; i < (int)TAB_COUNT_; ++i) {
                if (strcmp(tname, TABLE_NAMES[i]) == 0) {
                    t = (table_t)i;
                }
            }
            if (t == TAB_NONE) {
                return fail(path, lineno, "unknown table [%s] (allowed: controller, drive, machine, motor, motors, partition, bus)",
                            tname);
            }
            if ((t == TAB_MOTORS) != array) {
                return fail(path, lineno, t == TAB_MOTORS ? "motors must be an array of tables: [[motors]]"
                                                          : "[[%s]]: only motors is an array of tables", tname);
            }
            if (!array && seen_table[t]) {
                return fail(path, lineno, "table [%s] defined twice", tname);
            }
            seen_table[t] = 1;
            table = t;
            if (array) {
                ++element;
            }
            continue;
        }
        eq = strchr(s, '=');
        if (eq == NULL) {
            return fail(path, lineno, "expected 'key = value', got '%s'", s);
        }
        *eq = '\0';
        key = tbm_agentd_trim(s);
        value = tbm_agentd_trim(eq + 1);
        if (!bare_key(key) || strlen(key) >= KEY_MAX) {
            return fail(path, lineno, "expected a bare key (letters, digits, '_', '-'), got '%s'", key);
        }
        if (table == TAB_NONE) {
            return fail(path, lineno, "key '%s' outside a table (machine.py: [machine], [partition], ...)", key);
        }
        if (*value == '\0') {
            return fail(path, lineno, "%s: no value", key);
        }
        /* An array may span lines: join them up to the closing ']'. */
        if (*value == '[' && strchr(value, ']') == NULL) {
            char *end = value + strlen(value);
            size_t more_len;
            while (next != NULL && strchr(value, ']') == NULL) {
                char *more = next;
                next = strchr(more, '\n');
                if (next != NULL) {
                    *next++ = '\0';
                }
                ++lineno;
                cut_comment(more);
                more = tbm_agentd_trim(more);
                more_len = strlen(more); /* before the move: the source and the destination overlap */
                if ((size_t)(end - value) + more_len + 2u >= TBM_AGENTD_MACHINE_STR) {
                    return fail(path, start, "%s: array too long", key);
                }
                *end++ = ' ';
                memmove(end, more, more_len + 1u);
                end += more_len;
            }
            if (strchr(value, ']') == NULL) {
                return fail(path, start, "%s: the array is not closed with ']'", key);
            }
        }
        for (i = 0; i < g_n_entries; ++i) {
            if (g_entries[i].table == table && g_entries[i].element == (table == TAB_MOTORS ? element : 0) &&
                strcmp(g_entries[i].key, key) == 0) {
                return fail(path, start, "%s defined twice in [%s] (first on line %d)", key, TABLE_NAMES[table],
                            g_entries[i].line);
            }
        }
        if (g_n_entries >= MAX_ENTRIES) {
            return fail(path, start, "more than %d keys", MAX_ENTRIES);
        }
        e = &g_entries[g_n_entries];
        memset(e, 0, sizeof(*e));
        e->table = table;
        e->element = table == TAB_MOTORS ? element : 0;
        snprintf(e->key, sizeof(e->key), "%s", key);
        e->line = start;
        if (strlen(value) >= sizeof(e->text) || !parse_value(value, e, &why)) {
            return fail(path, start, "%s: %s: %s", key, why != NULL ? why : "value too long", value);
        }
        ++g_n_entries;
    }
    return 0;
}

/* ---- meaning ------------------------------------------------------------------------------- */

static int want_number(const char *path, const entry_t *e, double *out)
{
    if (e->kind != V_INT && e->kind != V_FLOAT) {
        return fail(path, e->line, "[%s] %s must be a number, got %s", TABLE_NAMES[e->table], e->key, e->text);
    }
    *out = e->number;
    return 0;
}

static int want_int(const char *path, const entry_t *e, long lo, long hi, long *out)
{
    if (e->kind != V_INT || e->number < (double)lo || e->number > (double)hi) {
        return fail(path, e->line, "[%s] %s must be an integer within %ld..%ld, got %s", TABLE_NAMES[e->table], e->key, lo,
                    hi, e->text);
    }
    *out = (long)e->number;
    return 0;
}

static const entry_t *find(table_t t, const char *key)
{
    int i;
    for (i = 0; i < g_n_entries; ++i) {
        if (g_entries[i].table == t && strcmp(g_entries[i].key, key) == 0) {
            return &g_entries[i];
        }
    }
    return NULL;
}

/* A motor parameter by name (tbm_motor_params_t); NULL if there is none. */
static double *motor_field(tbm_motor_params_t *mp, const char *key)
{
    static const char *const names[] = {"q", "J_d", "b_d", "J_c", "b_c", "r_i", "k_t", "c_t", "T_min_Nm", "T_max_Nm"};
    double *const fields[] = {&mp->q, &mp->J_d, &mp->b_d, &mp->J_c, &mp->b_c, &mp->r_i, &mp->k_t, &mp->c_t,
                              &mp->T_min_Nm, &mp->T_max_Nm};
    size_t i;
    for (i = 0; i < sizeof(names) / sizeof(names[0]); ++i) {
        if (strcmp(key, names[i]) == 0) {
            return fields[i];
        }
    }
    return NULL;
}

/* A motor parameter by name (tbm_motor_params_t, or T_N_Nm: the machine's rated torque of that
 * motor, which the node's trip rule takes, tbm_bus_set_rated); NULL if there is none. */
static double *motor_key(tbm_agentd_machine_t *m, int k, const char *key)
{
    static double none; /* [motor] checks the key on motor 0 only */
    if (strcmp(key, "T_N_Nm") == 0) {
        return k < TBM_MAX_MOTORS ? &m->T_N_Nm[k] : &none;
    }
    return motor_field(&m->params.motor[k], key);
}

static int mode_of(const char *s, tbm_mode_t *m)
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

static int allowed(const char *path, const entry_t *e, const char *const *keys, size_t n_keys, const char *list)
{
    size_t i;
    for (i = 0; i < n_keys; ++i) {
        if (strcmp(e->key, keys[i]) == 0) {
            return 0;
        }
    }
    return fail(path, e->line, "unknown key '%s' in [%s] (allowed: %s)", e->key, TABLE_NAMES[e->table], list);
}

/* The [controller] setting e as the daemon's setting text, into m->settings. */
static int add_setting(const char *path, const entry_t *e, tbm_agentd_machine_t *m)
{
    /* machine.py passes [controller] keys to native.default_settings, which knows `blocks` for block_len */
    const char *name = strcmp(e->key, "blocks") == 0 ? "block_len" : e->key;
    const int index = tbm_settings_find(name);
    tbm_agentd_machine_setting_t *s;
    int i;
    size_t used = 0u;
    if (index < 0) {
        return fail(path, e->line, "[controller] %s: not a controller setting (tbm-agent --help lists them)", e->key);
    }
    for (i = 0; i < m->n_settings; ++i) {
        if (m->settings[i].index == index) {
            return fail(path, e->line, "[controller] %s: the same setting as on line %d", e->key, m->settings[i].line);
        }
    }
    if (m->n_settings >= TBM_AGENTD_MACHINE_MAX_SETTINGS) {
        return fail(path, e->line, "too many controller settings");
    }
    s = &m->settings[m->n_settings++];
    s->index = index;
    s->line = e->line;
    s->value[0] = '\0';
    switch (e->kind) {
    case V_ARRAY:
        for (i = 0; i < e->n_array && used < sizeof(s->value); ++i) {
            used += (size_t)snprintf(s->value + used, sizeof(s->value) - used, "%s%ld", i ? "," : "", e->array[i]);
        }
        break;
    case V_BOOL:
        snprintf(s->value, sizeof(s->value), "%d", e->number != 0.0);
        break;
    case V_INT:
    case V_FLOAT:
        snprintf(s->value, sizeof(s->value), "%s", e->text);
        /* the daemon's number parser takes no '_' */
        for (i = 0, used = 0u; s->value[i] != '\0'; ++i) {
            if (s->value[i] != '_') {
                s->value[used++] = s->value[i];
            }
        }
        s->value[used] = '\0';
        break;
    case V_STRING:
    default:
        return fail(path, e->line, "[controller] %s: expected a number, true/false or an array, got \"%s\"", e->key, e->text);
    }
    return 0;
}

int tbm_agentd_machine_load(const char *path, tbm_agentd_machine_t *m)
{
    static const char *const machine_keys[] = {"name", "motors", "Ts_s"};
    static const char *const drive_keys[] = {"J_m", "b_m", "r_m"};
    static const char *const partition_keys[] = {"agents", "agent_of_motor"};
    static const char *const bus_keys[] = {"kind", "bitrate", "data_bitrate"};
    const entry_t *e;
    long l;
    double x = 0.0;
    int rc, i, n;
    tbm_err_t err;

    memset(m, 0, sizeof(*m));
    snprintf(m->path, sizeof(m->path), "%s", path);
    rc = lex(path);
    if (rc != 0) {
        return rc;
    }
    for (i = 0; i < g_n_entries; ++i) {
        e = &g_entries[i];
        rc = e->table == TAB_MACHINE   ? allowed(path, e, machine_keys, 3u, "Ts_s, motors, name")
             : e->table == TAB_DRIVE     ? allowed(path, e, drive_keys, 3u, "J_m, b_m, r_m")
             : e->table == TAB_PARTITION ? allowed(path, e, partition_keys, 2u, "agent_of_motor, agents")
             : e->table == TAB_BUS       ? allowed(path, e, bus_keys, 3u, "bitrate, data_bitrate, kind")
                                         : 0;
        if (rc != 0) {
            return rc;
        }
    }

    e = find(TAB_MACHINE, "motors");
    if (e == NULL) {
        return fail(path, 0, "[machine] motors is required");
    }
    rc = want_int(path, e, 1, TBM_MAX_MOTORS, &l);
    if (rc != 0) {
        return rc;
    }
    n = m->n_motors = (int)l;
    e = find(TAB_MACHINE, "name");
    if (e != NULL && e->kind != V_STRING) {
        return fail(path, e->line, "[machine] name must be a \"string\"");
    }
    snprintf(m->name, sizeof(m->name), "%s", e != NULL ? e->text : path);
    m->Ts_s = 0.01;
    e = find(TAB_MACHINE, "Ts_s");
    if (e != NULL) {
        rc = want_number(path, e, &m->Ts_s);
        if (rc != 0) {
            return rc;
        }
        m->line_Ts_s = e->line;
    }

    /* Parameters: Table 1, [drive], then [motor] for every motor, then each [[motors]] (machine.py's order). */
    err = tbm_params_default(&m->params, n);
    if (err != TBM_OK) {
        return fail(path, 0, "tbm_params_default(%d): %s", n, tbm_err_str(err));
    }
    for (i = 0; i < TBM_MAX_MOTORS; ++i) {
        m->T_N_Nm[i] = TBM_SUPERV_T_N_DEFAULT_NM;
    }
    for (i = 0; i < g_n_entries; ++i) {
        e = &g_entries[i];
        if (e->table == TAB_DRIVE) {
            rc = want_number(path, e, &x);
            if (rc != 0) {
                return rc;
            }
            *(e->key[0] == 'J' ? &m->params.J_m : e->key[0] == 'b' ? &m->params.b_m : &m->params.r_m) = x;
        } else if (e->table == TAB_MOTOR) {
            int k;
            if (motor_key(m, 0, e->key) == NULL) {
                return fail(path, e->line, "unknown key '%s' in [motor] (allowed: J_c, J_d, T_N_Nm, T_max_Nm, T_min_Nm, b_c, b_d, c_t, k_t, q, r_i)",
                            e->key);
            }
            rc = want_number(path, e, &x);
            if (rc != 0) {
                return rc;
            }
            for (k = 0; k < n; ++k) {
                *motor_key(m, k, e->key) = x;
            }
        }
    }
    {
        int el;
        for (el = 0;; ++el) {
            const entry_t *idx = NULL;
            int any = 0;
            for (i = 0; i < g_n_entries; ++i) {
                if (g_entries[i].table == TAB_MOTORS && g_entries[i].element == el) {
                    any = 1;
                    if (strcmp(g_entries[i].key, "index") == 0) {
                        idx = &g_entries[i];
                    }
                }
            }
            if (!any) {
                /* an empty [[motors]] element has no index either: machine.py refuses it */
                int more = 0;
                for (i = 0; i < g_n_entries; ++i) {
                    more |= g_entries[i].table == TAB_MOTORS && g_entries[i].element > el;
                }
                if (!more) {
                    break;
                }
                return fail(path, 0, "[[motors]] number %d needs index within 1..%d", el + 1, n);
            }
            if (idx == NULL) {
                return fail(path, 0, "[[motors]] number %d needs index within 1..%d", el + 1, n);
            }
            rc = want_int(path, idx, 1, n, &l);
            if (rc != 0) {
                return rc;
            }
            for (i = 0; i < g_n_entries; ++i) {
                e = &g_entries[i];
                if (e->table != TAB_MOTORS || e->element != el || e == idx) {
                    continue;
                }
                if (motor_key(m, 0, e->key) == NULL) {
                    return fail(path, e->line, "unknown key '%s' in [[motors]] index %ld", e->key, l);
                }
                rc = want_number(path, e, &x);
                if (rc != 0) {
                    return rc;
                }
                *motor_key(m, (int)l - 1, e->key) = x;
            }
        }
    }
    err = tbm_params_check(&m->params);
    if (err != TBM_OK) {
        return fail(path, 0, "the drive parameters are rejected by the library: %s", tbm_err_str(err));
    }

    /* Controller: coordination, iterations, the settings. */
    m->mode = TBM_MODE_SEQUENTIAL;
    m->iterations = 3;
    for (i = 0; i < g_n_entries; ++i) {
        e = &g_entries[i];
        if (e->table != TAB_CONTROLLER) {
            continue;
        }
        if (strcmp(e->key, "coordination") == 0) {
            if (e->kind != V_STRING || !mode_of(e->text, &m->mode)) {
                return fail(path, e->line, "[controller] coordination: unknown mode %s (tbm-agent --help lists them)", e->text);
            }
        } else if (strcmp(e->key, "iterations") == 0) {
            rc = want_int(path, e, 1, TBM_PROTO_MAX_ITERATIONS, &l);
            if (rc != 0) {
                return rc;
            }
            m->iterations = (int)l;
            m->line_iterations = e->line;
        } else if (strcmp(e->key, "Ts_s") == 0 || strcmp(e->key, "max_iterations") == 0) {
            return fail(path, e->line, "[controller] %s: set it as %s", e->key,
                        e->key[0] == 'T' ? "[machine] Ts_s" : "[controller] iterations");
        } else {
            rc = add_setting(path, e, m);
            if (rc != 0) {
                return rc;
            }
        }
    }

    /* Partition: machine.py's defaults (contiguous groups; one agent when centralized). */
    m->n_agents = n > 1 ? 2 : 1;
    e = find(TAB_PARTITION, "agents");
    if (e != NULL) {
        rc = want_int(path, e, 1, n < TBM_MAX_AGENTS ? n : TBM_MAX_AGENTS, &l);
        if (rc != 0) {
            return rc;
        }
        m->n_agents = (int)l;
    }
    if (m->mode == TBM_MODE_CENTRALIZED) {
        m->n_agents = 1;
    }
    e = find(TAB_PARTITION, "agent_of_motor");
    if (e == NULL) {
        for (i = 0; i < n; ++i) {
            m->agent_of_motor[i] = (i * m->n_agents) / n;
        }
    } else {
        if (e->kind != V_ARRAY || e->n_array != n) {
            return fail(path, e->line, "[partition] agent_of_motor needs %d integers (1-based agents)", n);
        }
        for (i = 0; i < n; ++i) {
            if (e->array[i] < 1 || e->array[i] > m->n_agents) {
                return fail(path, e->line, "[partition] agent_of_motor: motor %d is owned by agent %ld, but there are %d agents",
                            i + 1, e->array[i], m->n_agents);
            }
            m->agent_of_motor[i] = (int)e->array[i] - 1;
        }
    }

    /* Bus. */
    m->bus_kind = TBM_BUS_CLASSIC;
    m->bitrate = 1000000L;
    m->data_bitrate = 5000000L;
    e = find(TAB_BUS, "kind");
    if (e != NULL) {
        if (e->kind != V_STRING || (strcmp(e->text, "classic") != 0 && strcmp(e->text, "fd") != 0)) {
            return fail(path, e->line, "[bus] kind must be one of classic, fd, got %s", e->text);
        }
        m->bus_kind = e->text[0] == 'f' ? TBM_BUS_FD : TBM_BUS_CLASSIC;
    }
    e = find(TAB_BUS, "bitrate");
    if (e != NULL && (rc = want_int(path, e, 1, 2147483647L, &m->bitrate)) != 0) {
        return rc;
    }
    e = find(TAB_BUS, "data_bitrate");
    if (e != NULL && (rc = want_int(path, e, 1, 2147483647L, &m->data_bitrate)) != 0) {
        return rc;
    }
    return 0;
}
