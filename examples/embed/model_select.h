/* model_select.h: pick the emitted model at compile time (shared by host.c and host.cpp).
 *
 *   -DMODEL_NAME=polytrope_2d -DMODEL_UPPER=POLYTROPE_2D   (required)
 *   -DMODEL_HEADER='"polytrope_2d.h"'                      (default: "MODEL_NAME.h")
 *   -DMODEL_HAS_PRESSURE=0   for a model without internal energy (no pressure/du_dt arrays)
 * MODEL(evaluate) is polytrope_2d_evaluate, MODEL_C(DIMENSION) is POLYTROPE_2D_DIMENSION.
 */
#ifndef MODEL_SELECT_H
#define MODEL_SELECT_H

#if !defined(MODEL_NAME) || !defined(MODEL_UPPER)
#error "define MODEL_NAME and MODEL_UPPER, e.g. -DMODEL_NAME=polytrope_2d -DMODEL_UPPER=POLYTROPE_2D"
#endif
#ifndef MODEL_HAS_PRESSURE
#define MODEL_HAS_PRESSURE 1
#endif

#define MODEL_STR_(x) #x
#define MODEL_STR(x) MODEL_STR_(x)
#define MODEL_CAT_(a, b) a##_##b
#define MODEL_CAT(a, b) MODEL_CAT_(a, b)
#define MODEL(suffix) MODEL_CAT(MODEL_NAME, suffix)
#define MODEL_C(suffix) MODEL_CAT(MODEL_UPPER, suffix)

#ifdef MODEL_HEADER
#include MODEL_HEADER
#else
#include MODEL_STR(MODEL_NAME.h)
#endif

#if MODEL_C(ABI_VERSION) != 3
#error "these hosts are written against ABI version 3"
#endif
#define DIM MODEL_C(DIMENSION)

#endif
