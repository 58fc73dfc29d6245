/* SPDX-License-Identifier: Apache-2.0 */
/**
 * @file tbm_settings.h
 * @brief The controller settings by name: one implementation for the daemon, the rig and the
 *        library's own checks.
 *
 * The settings table (tbm_schema_setting(), tbm/tbm_schema.h) is generated from the schema
 * firmware/schema/tbm.toml: every field of tbm_agent_settings_t that is not the structure of the
 * controller (mode, n_agents, agent_of_motor) with its C type, range, default, unit and help.
 * tbm_agent_settings_default() sets the table's defaults and tbm_agent_settings_check() checks its
 * ranges here, so a setting's range exists once. Text is the caller's: the library never parses
 * numbers (the daemon parses its command line, the rig has Python's numbers) and never prints.
 */
#ifndef TBM_SETTINGS_H
#define TBM_SETTINGS_H

#include "tbm/tbm_agent.h"

#ifdef __cplusplus
extern "C" {
#endif

/** Index of the setting called `name` (ASCII case ignored, '-' and '_' alike); -1 if there is none
 *  (or name is NULL). */
int tbm_settings_find(const char *name);

/**
 * Set scalar setting `index` (INT, BOOL, DOUBLE) of s to value. Setting `horizon` also sets the
 * blocks to tbm_settings_default_blocks() of the new horizon when they are that of the old one
 * (i.e. not set otherwise), so that a horizon alone works in either order with block_len. TBM_OK; the setting's error
 * (tbm_setting_t.error, e.g. TBM_ERR_WEIGHT) if value is not finite, outside the range or, for INT
 * and BOOL, not an integer; TBM_ERR_SETTING for a LIST or an unknown index; TBM_ERR_NULL. s is
 * unchanged unless TBM_OK.
 */
tbm_err_t tbm_settings_set(tbm_agent_settings_t *s, int index, double value);

/**
 * The default input-block layout for the horizon Hp (samples), into block_len (TBM_MAX_BLOCKS
 * entries); returns the number of blocks N, or -1 for Hp < 1 or block_len NULL. The rule: the
 * schema's default blocks (1, 2, 4, ..., for Hp = 300) in order while their sum stays <= Hp; a
 * remainder r = Hp - sum that is at least half the last block taken becomes a block of its own,
 * a shorter one lengthens that block. For Hp at or above the default's sum this is the default
 * itself (its last block extends to Hp, as every layout's does). E.g. Hp = 100: 1, 2, 4, 8, 16,
 * 32, 37.
 */
int tbm_settings_default_blocks(int horizon, int *block_len);
/** Set LIST setting `index` to count entries (its count field too): TBM_OK; the setting's error for
 *  count outside 1..max_count or an entry outside the range; TBM_ERR_SETTING if not a LIST. */
tbm_err_t tbm_settings_set_list(tbm_agent_settings_t *s, int index, const int *values, int count);

/** The value of scalar setting `index` (an int as a double). */
tbm_err_t tbm_settings_get(const tbm_agent_settings_t *s, int index, double *value);

/** LIST setting `index`: *values points at its entries in s; returns their count, -1 on bad arguments. */
int tbm_settings_get_list(const tbm_agent_settings_t *s, int index, const int **values);

/** Every setting of the table to its default (the other fields are untouched). */
tbm_err_t tbm_settings_reset(tbm_agent_settings_t *s);

/**
 * Every setting of the table within its range (LIST: its count and every entry), in table order:
 * TBM_OK, or the first offender's error with *bad (may be NULL) its index (-1 when TBM_OK).
 * The rules between fields (the blocks within the horizon, QP sizes, the partition) are
 * tbm_agent_settings_check's.
 */
tbm_err_t tbm_settings_check(const tbm_agent_settings_t *s, int *bad);

/** What a bus node accepts on top (tbm_setting_t.bus_max, e.g. p_max <= TBM_PROTO_MAX_ITERATIONS):
 *  TBM_OK, or TBM_ERR_SETTING with *bad (may be NULL) the first offender. Checked by tbm_bus_init. */
tbm_err_t tbm_settings_check_bus(const tbm_agent_settings_t *s, int *bad);

#ifdef __cplusplus
}
#endif

#endif /* TBM_SETTINGS_H */
