/* Drives the FMI 3.0 API of a generated FMU under AddressSanitizer and UBSan:
 * tests/fmu/test_sanitizers.py. Every call checks the status the wrapper must return. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi3Functions.h"
#include "model_config.h"
static void logger(fmi3InstanceEnvironment e, fmi3Status s, fmi3String c, fmi3String m) { (void)e; (void)s; (void)c; (void)m; }
static fmi3Instance make(const char* name, const char* token) {
  return fmi3InstantiateCoSimulation(name, token, NULL, fmi3False, fmi3True, fmi3False, fmi3False, NULL, 0, NULL, logger, NULL);
}
int main(void) {
  fmi3Instance a = make("a", MODEL_GUID), b = make("b", MODEL_GUID);
  fmi3ValueReference vr[] = {0, 999, VR_Y, VR_X0, VR_TIME, VR_INT0 + INT_MAX_SUBSTEPS};
  double v[3] = {0.5, 1.0, 0.0};
  fmi3Int32 iv[1] = {0};
  fmi3Boolean event, terminate, early;
  double last;
  fmi3FMUState s = NULL, s2 = NULL;
  size_t size = 0; unsigned char* buf;
  int k, bad = 0;
  if (!a || !b || make("c", "{x}") != NULL) return 1;
  bad += fmi3GetFloat64(a, vr, 1, v, 1) != fmi3Error;
  bad += fmi3EnterInitializationMode(a, fmi3False, 0.0, 0.0, fmi3True, 1.0) != fmi3OK;
  bad += fmi3SetFloat64(a, vr, 1, v, 1) != fmi3OK;
  bad += fmi3SetFloat64(a, vr, 2, v, 2) != fmi3Error;
  bad += fmi3SetFloat64(a, vr, 1, v, 2) != fmi3Error;
  bad += fmi3SetFloat64(a, vr + 3, 1, v, 1) != fmi3Error;
  bad += fmi3GetFloat64(a, vr + 2, 3, v, 3) != fmi3OK;
  bad += fmi3GetInt32(a, vr + 5, 1, iv, 1) != fmi3OK;
  iv[0] = 0;
  bad += fmi3SetInt32(a, vr + 5, 1, iv, 1) != fmi3Error;
  bad += fmi3ExitInitializationMode(a) != fmi3OK;
  for (k = 0; k < 50; ++k)
    bad += fmi3DoStep(a, k * 0.01, 0.01, fmi3True, &event, &terminate, &early, &last) != fmi3OK;
  bad += fmi3DoStep(a, 0.5, 0.01, fmi3True, NULL, &terminate, &early, &last) != fmi3Error;
  bad += fmi3GetFMUState(a, &s) != fmi3OK;
  bad += fmi3SerializedFMUStateSize(a, s, &size) != fmi3OK;
  buf = malloc(size);
  bad += fmi3SerializeFMUState(a, s, buf, size) != fmi3OK;
  bad += fmi3SerializeFMUState(a, s, buf, size - 1) != fmi3Error;
  bad += fmi3DeserializeFMUState(b, buf, size, &s2) != fmi3OK;
  bad += fmi3DeserializeFMUState(b, buf, size - 3, &s2) != fmi3Error;
  bad += fmi3SetFMUState(b, s2) != fmi3OK;
  bad += fmi3SetFMUState(b, NULL) != fmi3Error;
  bad += fmi3DoStep(b, 0.5, 0.01, fmi3True, &event, &terminate, &early, &last) != fmi3OK;
  bad += fmi3DoStep(b, 0.2, 0.01, fmi3True, &event, &terminate, &early, &last) != fmi3Error;
  bad += fmi3DoStep(b, 0.51, 1e6, fmi3True, &event, &terminate, &early, &last) != fmi3Error;
  bad += fmi3GetDirectionalDerivative(b, vr + 2, 1, vr + 3, 1, v, 1, v + 1, 1) != fmi3OK;
  bad += fmi3GetDirectionalDerivative(b, vr + 2, 1, vr + 3, 1, v, 2, v + 1, 1) != fmi3Error;
  bad += fmi3GetAdjointDerivative(b, NULL, 0, NULL, 0, NULL, 0, NULL, 0) != fmi3Error;
  bad += fmi3EnterEventMode(b) != fmi3Error;
  bad += fmi3GetBoolean(b, vr, 1, (fmi3Boolean*)iv, 1) != fmi3Error;
  bad += fmi3SetDebugLogging(b, fmi3True, 0, NULL) != fmi3OK;
  bad += fmi3Reset(a) != fmi3OK;
  bad += fmi3FreeFMUState(a, &s) != fmi3OK;
  bad += fmi3FreeFMUState(b, &s2) != fmi3OK;
  bad += fmi3Terminate(b) != fmi3OK;
  bad += fmi3InstantiateModelExchange("m", MODEL_GUID, NULL, fmi3False, fmi3False, NULL, logger) != NULL;
  fmi3FreeInstance(a); fmi3FreeInstance(b); fmi3FreeInstance(NULL);
  free(buf);
  printf("bad=%d\n", bad);
  return bad != 0;
}
