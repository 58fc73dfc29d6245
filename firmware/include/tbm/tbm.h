/* SPDX-License-Identifier: Apache-2.0 */
/**
 * @file tbm.h
 * @brief Umbrella header of the TBM cutterhead drive-controller library.
 */
#ifndef TBM_H
#define TBM_H

#include "tbm/tbm_config.h"
#include "tbm/tbm_schema.h"
#include "tbm/tbm_types.h"
#include "tbm/tbm_model.h"
#include "tbm/tbm_qp.h"
#include "tbm/tbm_plaus.h"
#include "tbm/tbm_superv.h"
#include "tbm/tbm_agent.h"
#include "tbm/tbm_settings.h"
#include "tbm/tbm_coord.h"
#include "tbm/tbm_proto.h"
#include "tbm/tbm_cia402.h"
#include "tbm/tbm_bus.h"
#include "tbm/tbm_abi.h"
#include "tbm/tbm_machine.h"

#endif /* TBM_H */
