/* SPDX-License-Identifier: Apache-2.0 */
/*
 * The configuration of the agent daemon tbm-agent: its options, the config file and the
 * controller settings, resolved into the agent's and the node's settings. Built into tbm-agent only
 * (firmware/app/tbm-agent/, see the Makefile).
 *
 * The controller settings are the library's settings table (tbm_settings.h, generated from
 * firmware/schema/tbm.toml): their names, types, ranges, defaults and help come from there, and
 * setting one by name is the library's tbm_settings_set; this unit only parses the text and says
 * what is wrong with it. Every message goes to stderr as one line "tbm-agent: ...".
 */
#ifndef TBM_AGENTD_CONFIG_H
#define TBM_AGENTD_CONFIG_H

#include <stdint.h>
#include <stdio.h>

#include "tbm/tbm.h"
#include "tbm/tbm_port.h"

#define TBM_AGENTD_PROG "tbm-agent"
#define TBM_AGENTD_VERSION "0.1.0"

/* Exit codes (also in --help and docs/agent.md). */
#define TBM_AGENTD_EXIT_CLEAN 0     /* clean shutdown (SIGINT / SIGTERM), --help, --version, --print-config */
#define TBM_AGENTD_EXIT_SYSTEM 1    /* other system failure (signal handlers, the ready file) */
#define TBM_AGENTD_EXIT_CONFIG 2    /* bad option or configuration */
#define TBM_AGENTD_EXIT_CAN_OPEN 3  /* cannot open the CAN interface */
#define TBM_AGENTD_EXIT_CAN_IO 4    /* CAN I/O failure at run time */
#define TBM_AGENTD_EXIT_LIBRARY 5   /* library error (initialisation or run time) */

/* Longest interface name and ready-file path the options take (bytes, with the NUL). */
#define TBM_AGENTD_MAX_STR 256

/* The resolved configuration of one agent node. */
typedef struct {
    long id;                                  /* this agent, 1-based */
    int n_motors;                             /* n of the controller */
    int motors[TBM_MAX_MOTORS];               /* --motors, 1-based, as given */
    int n_motors_list;
    char bus[TBM_AGENTD_MAX_STR];             /* CAN interface */
    int verbose;                              /* one line per sample on stderr */
    char ready_file[TBM_AGENTD_MAX_STR * 4];  /* "" if none */
    int print_config;                         /* --print-config: print and exit */
    tbm_agent_settings_t settings;            /* the agent's (and the controller's) settings */
    tbm_bus_settings_t bus_settings;          /* the node's */
    tbm_params_t params;                      /* the drive's: Table 1, or the machine file's */
    double T_N_Nm[TBM_MAX_MOTORS];            /* rated torque of each motor for the node's trip rule, N m
                                                 (the machine file's T_N_Nm, default 1875) */
    char machine[TBM_AGENTD_MAX_STR];         /* --machine FILE, "" if none */
    char machine_name[TBM_AGENTD_MAX_STR];    /* its [machine] name */
    long bitrate, data_bitrate;               /* the machine file's [bus] bit rates, bit/s (0 without one) */
} tbm_agentd_config_t;

/* Resolve the configuration: the library's defaults, then the config file (--config), then the
 * command line (the last occurrence wins), checked as far as the library allows before anything is
 * built. With --machine FILE (tbm_agentd_machine.h) the machine file sets the drive's parameters,
 * the structure (motors, agents, partition, mode, iterations, Ts, bus kind) and the controller
 * settings; an option or setting of the command line or the config file that differs from it is
 * an error (the same value is accepted). Returns 0, or an exit code with its message printed. */
int tbm_agentd_config_parse(int argc, char **argv, tbm_agentd_config_t *cfg);

/* --help: the options, the controller settings with their defaults and ranges, the config file
 * format and the exit codes. */
void tbm_agentd_config_usage(FILE *out);

/* --version: the program, the library and this build's maxima. */
void tbm_agentd_config_version(FILE *out);

/* --print-config: the resolved configuration as a valid config file, for the built agent (its info)
 * and node (its n_ids receive identifiers). */
void tbm_agentd_config_print(FILE *out, const tbm_agentd_config_t *cfg, const tbm_agent_info_t *info,
                             const uint32_t *rx_ids, int n_ids);

/* 1 if a library error is the configuration's fault (exit 2), 0 if it is the library's (exit 5). */
int tbm_agentd_config_error(tbm_err_t e);

/** s without leading and trailing white space (modified in place: the end is cut with a NUL). */
char *tbm_agentd_trim(char *s);

/* One message line on stderr: "tbm-agent: " fmt. */
void tbm_agentd_msg(const char *fmt, ...) __attribute__((format(printf, 1, 2)));

#endif /* TBM_AGENTD_CONFIG_H */
