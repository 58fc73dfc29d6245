/* SPDX-License-Identifier: Apache-2.0 */
/*
 * The machine file (TOML) for the agent daemon: `tbm-agent --machine FILE --id I`.
 *
 * The same file drives `tbm-hil sim|run --machine FILE` and the cache generator
 * (hil/src/tbmhil/control/machine.py, tools/gen_cache.py); this unit reads exactly the keys that
 * machine.py reads, with the same defaults, so that every reader builds the same controller (the
 * same tbm_agent_config_hash). It parses the subset of TOML those files use: [table] and
 * [[motors]] headers, `key = value` with bare keys, values that are basic strings without escapes,
 * integers, floats, booleans and arrays of integers (which may span lines), '#' comments. Anything
 * else is an error with the file and the line, printed as "tbm-agent: FILE:LINE: ...".
 */
#ifndef TBM_AGENTD_MACHINE_H
#define TBM_AGENTD_MACHINE_H

#include "tbm/tbm.h"

/* Longest path, machine name and setting value text (bytes, with the NUL). */
#define TBM_AGENTD_MACHINE_STR 256
/* Most [controller] settings one file may set (each setting once). */
#define TBM_AGENTD_MACHINE_MAX_SETTINGS 64

/* One [controller] setting of the file, as text the daemon's setting parser takes (a list as
 * "1,2,4", a boolean as "1" or "0"), for tbm_settings_set through the daemon's checks. */
typedef struct {
    int index;                             /* tbm_settings_find index */
    int line;                              /* line in the file */
    char value[TBM_AGENTD_MACHINE_STR];
} tbm_agentd_machine_setting_t;

/* A machine as the daemon builds its agent for it (the defaults of machine.py filled in). */
typedef struct {
    char path[TBM_AGENTD_MACHINE_STR];
    char name[TBM_AGENTD_MACHINE_STR];
    int n_motors;                          /* [machine] motors (required) */
    double Ts_s;                           /* [machine] Ts_s, s (default 0.01) */
    int line_Ts_s;                         /* its line, 0 if defaulted */
    tbm_params_t params;                   /* Table 1, then [drive], [motor], [[motors]] */
    double T_N_Nm[TBM_MAX_MOTORS];         /* [motor] / [[motors]] T_N_Nm: rated torque of each motor for the
                                              node's trip rule, N m (default 1875; tbm_bus_set_rated checks it) */
    int n_agents;                          /* [partition] agents (default 2, 1 for one motor or centralized) */
    int agent_of_motor[TBM_MAX_MOTORS];    /* 0-based (default: contiguous groups) */
    tbm_mode_t mode;                       /* [controller] coordination (default sequential) */
    int iterations;                        /* [controller] iterations = p_max (default 3) */
    int line_iterations;                   /* its line, 0 if defaulted */
    tbm_bus_kind_t bus_kind;               /* [bus] kind (default classic) */
    long bitrate;                          /* [bus] bitrate, bit/s (default 1 000 000; the interface's, not used here) */
    long data_bitrate;                     /* [bus] data_bitrate, bit/s (default 5 000 000; idem) */
    int n_settings;
    tbm_agentd_machine_setting_t settings[TBM_AGENTD_MACHINE_MAX_SETTINGS];
} tbm_agentd_machine_t;

/* Read and check the machine file at path into m. Returns 0, or TBM_AGENTD_EXIT_CONFIG with one
 * message printed that names the file, the line and the key. */
int tbm_agentd_machine_load(const char *path, tbm_agentd_machine_t *m);

#endif /* TBM_AGENTD_MACHINE_H */
