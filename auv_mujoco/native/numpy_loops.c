/* numpy's own float64 inner loops for the native core: read from a ufunc object through numpy's header.
 *
 * The C law and callback call numpy's sin/cos/tanh/exp loops (not libm) so that they round exactly as the numpy
 * reference does. The loader (auv_mujoco/native/loader.py) passes each ufunc object here, stores the loop in an
 * auv_func, and then checks it bit for bit against numpy on a test vector (libm is used for any that fails).
 * PyUFuncObject is numpy's structure (numpy/ufuncobject.h; its head, read here, is the same in numpy 1.x and
 * 2.x): it is taken from numpy's header at build time, never mirrored by hand.
 */

#include <Python.h>
#include <string.h>

#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION
#define NO_IMPORT_ARRAY
#define NO_IMPORT_UFUNC
#include <numpy/ndarraytypes.h>
#include <numpy/ufuncobject.h>

#include "auv_native.h"

int auv_numpy_loop(const void *ufunc, const char *name, auv_func *out) {
  const PyUFuncObject *uf = (const PyUFuncObject *)ufunc;
  out->fn = NULL;
  out->data = NULL;
  if (!uf || uf->nin != 1 || uf->nout != 1 || uf->nargs != 2 || !uf->name || strcmp(uf->name, name) != 0)
    return 0;
  for (int i = 0; i < uf->ntypes; i++) {
    if (uf->types[2 * i] == NPY_DOUBLE && uf->types[2 * i + 1] == NPY_DOUBLE) {
      out->fn = (auv_npy_loop)uf->functions[i];
      out->data = (void *)uf->data[i];
      return out->fn != NULL;
    }
  }
  return 0;
}
