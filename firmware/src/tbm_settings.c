/* SPDX-License-Identifier: Apache-2.0 */
/* The controller settings by name, driven by the generated settings table (tbm_schema.c). */
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "tbm/tbm_settings.h"

static char fold(char c)
{
    if (c == '-') {
        return '_';
    }
    return (c >= 'A' && c <= 'Z') ? (char)(c - 'A' + 'a') : c;
}

static int same_name(const char *a, const char *b)
{
    for (; *a != '\0' && *b != '\0'; ++a, ++b) {
        if (fold(*a) != fold(*b)) {
            return 0;
        }
    }
    return *a == '\0' && *b == '\0';
}

/* The field of a setting inside s (offsets from the table: offsetof of the field). */
static double *dfield(tbm_agent_settings_t *s, const tbm_setting_t *d)
{
    return (double *)(void *)((char *)s + d->offset);
}

static int *ifield(tbm_agent_settings_t *s, size_t offset)
{
    return (int *)(void *)((char *)s + offset);
}

static const int *cifield(const tbm_agent_settings_t *s, size_t offset)
{
    return (const int *)(const void *)((const char *)s + offset);
}

static int in_range(const tbm_setting_t *d, double x, double hi)
{
    const int lo_ok = d->min_open ? x > d->min : x >= d->min;
    const int hi_ok = d->max_open ? x < hi : x <= hi;
    /* NaN fails both comparisons */
    if (!isfinite(x) || !lo_ok || !hi_ok) {
        return 0;
    }
    /* integers must be integral; an int setting's range lies within int, so the cast is defined */
    return d->type == TBM_SETTING_DOUBLE || (double)(long)x == x;
}

int tbm_settings_find(const char *name)
{
    int i;
    if (name == NULL) {
        return -1;
    }
    for (i = 0; i < TBM_SETTING_COUNT; ++i) {
        if (same_name(name, tbm_schema_setting(i)->name)) {
            return i;
        }
    }
    return -1;
}

int tbm_settings_default_blocks(int horizon, int *block_len)
{
    const tbm_setting_t *d = tbm_schema_setting(tbm_settings_find("block_len"));
    int n = 0, sum = 0;
    if (block_len == NULL || horizon < 1 || d == NULL || d->def_count < 1) {
        return -1;
    }
    while (n < d->def_count && sum + d->def_list[n] <= horizon) {
        block_len[n] = d->def_list[n];
        sum += block_len[n];
        ++n;
    }
    if (n < d->def_count && sum < horizon) {
        const int r = horizon - sum;
        if (n == 0 || 2 * r >= block_len[n - 1]) {
            block_len[n] = r; /* a block of its own */
            ++n;
        } else {
            block_len[n - 1] += r;
        }
    }
    return n;
}

/* Setting the horizon: the blocks follow it while they are the default layout of the old one. */
static void follow_horizon(tbm_agent_settings_t *s, int old_horizon)
{
    int old_blocks[TBM_MAX_BLOCKS];
    const int n_old = tbm_settings_default_blocks(old_horizon, old_blocks);
    if (n_old == s->n_blocks && memcmp(old_blocks, s->block_len, (size_t)n_old * sizeof(int)) == 0) {
        s->n_blocks = tbm_settings_default_blocks(s->horizon, s->block_len);
    }
}

tbm_err_t tbm_settings_set(tbm_agent_settings_t *s, int index, double value)
{
    const tbm_setting_t *d = tbm_schema_setting(index);
    const int old_horizon = s == NULL ? 0 : s->horizon;
    if (s == NULL) {
        return TBM_ERR_NULL;
    }
    if (d == NULL || d->type == TBM_SETTING_LIST) {
        return TBM_ERR_SETTING;
    }
    if (!in_range(d, value, d->max)) {
        return d->error;
    }
    if (d->type == TBM_SETTING_DOUBLE) {
        *dfield(s, d) = value;
    } else {
        *ifield(s, d->offset) = (int)value; /* integral and within an int range (checked) */
    }
    if (d->offset == (size_t)offsetof(tbm_agent_settings_t, horizon)) {
        follow_horizon(s, old_horizon);
    }
    return TBM_OK;
}

tbm_err_t tbm_settings_set_list(tbm_agent_settings_t *s, int index, const int *values, int count)
{
    const tbm_setting_t *d = tbm_schema_setting(index);
    int i;
    if (s == NULL || values == NULL) {
        return TBM_ERR_NULL;
    }
    if (d == NULL || d->type != TBM_SETTING_LIST) {
        return TBM_ERR_SETTING;
    }
    if (count < 1 || count > d->max_count) {
        return d->error;
    }
    for (i = 0; i < count; ++i) {
        if (!in_range(d, (double)values[i], d->max)) {
            return d->error;
        }
    }
    memcpy(ifield(s, d->offset), values, (size_t)count * sizeof(int));
    *ifield(s, d->count_offset) = count;
    return TBM_OK;
}

tbm_err_t tbm_settings_get(const tbm_agent_settings_t *s, int index, double *value)
{
    const tbm_setting_t *d = tbm_schema_setting(index);
    if (s == NULL || value == NULL) {
        return TBM_ERR_NULL;
    }
    if (d == NULL || d->type == TBM_SETTING_LIST) {
        return TBM_ERR_SETTING;
    }
    if (d->type == TBM_SETTING_DOUBLE) {
        *value = *(const double *)(const void *)((const char *)s + d->offset);
    } else {
        *value = (double)*cifield(s, d->offset);
    }
    return TBM_OK;
}

int tbm_settings_get_list(const tbm_agent_settings_t *s, int index, const int **values)
{
    const tbm_setting_t *d = tbm_schema_setting(index);
    if (s == NULL || values == NULL || d == NULL || d->type != TBM_SETTING_LIST) {
        return -1;
    }
    *values = cifield(s, d->offset);
    return *cifield(s, d->count_offset);
}

tbm_err_t tbm_settings_reset(tbm_agent_settings_t *s)
{
    int i;
    if (s == NULL) {
        return TBM_ERR_NULL;
    }
    for (i = 0; i < TBM_SETTING_COUNT; ++i) {
        const tbm_setting_t *d = tbm_schema_setting(i);
        if (d->type == TBM_SETTING_LIST) {
            /* tbm_schema.c fails to compile when the default does not fit max_count */
            memcpy(ifield(s, d->offset), d->def_list, (size_t)d->def_count * sizeof(int));
            *ifield(s, d->count_offset) = d->def_count;
        } else if (d->type == TBM_SETTING_DOUBLE) {
            *dfield(s, d) = d->def;
        } else {
            *ifield(s, d->offset) = (int)d->def;
        }
    }
    return TBM_OK;
}

/* Setting d of s within [min, hi]. */
static int setting_ok(const tbm_agent_settings_t *s, const tbm_setting_t *d, double hi)
{
    if (d->type == TBM_SETTING_LIST) {
        const int n = *cifield(s, d->count_offset);
        const int *v = cifield(s, d->offset);
        int i;
        if (n < 1 || n > d->max_count) {
            return 0;
        }
        for (i = 0; i < n; ++i) {
            if (!in_range(d, (double)v[i], hi)) {
                return 0;
            }
        }
        return 1;
    }
    if (d->type == TBM_SETTING_DOUBLE) {
        return in_range(d, *(const double *)(const void *)((const char *)s + d->offset), hi);
    }
    return in_range(d, (double)*cifield(s, d->offset), hi);
}

/* Every setting within its range (bus = 0: the agent's maxima, the setting's own error code) or,
 * where a bus node allows less (bus = 1), within the bus maxima (TBM_ERR_SETTING). */
static tbm_err_t check_all(const tbm_agent_settings_t *s, int *bad, int bus)
{
    int i;
    if (bad != NULL) {
        *bad = -1;
    }
    if (s == NULL) {
        return TBM_ERR_NULL;
    }
    for (i = 0; i < TBM_SETTING_COUNT; ++i) {
        const tbm_setting_t *d = tbm_schema_setting(i);
        const int fails = bus ? (d->bus_max < d->max && !setting_ok(s, d, d->bus_max)) : !setting_ok(s, d, d->max);
        if (fails) {
            if (bad != NULL) {
                *bad = i;
            }
            return bus ? TBM_ERR_SETTING : d->error;
        }
    }
    return TBM_OK;
}

tbm_err_t tbm_settings_check(const tbm_agent_settings_t *s, int *bad)
{
    return check_all(s, bad, 0);
}

tbm_err_t tbm_settings_check_bus(const tbm_agent_settings_t *s, int *bad)
{
    return check_all(s, bad, 1);
}
