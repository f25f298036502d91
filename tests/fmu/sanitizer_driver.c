/* Drives the FMI 2.0 API of a generated FMU under AddressSanitizer and UBSan:
 * tests/fmu/test_sanitizers.py. Every call checks the status the wrapper must return. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"
#include "model_config.h"
static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c, fmi2String m, ...) { (void)e; (void)n; (void)s; (void)c; (void)m; }
int main(void) {
  fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
  fmi2Component a = fmi2Instantiate("a", fmi2CoSimulation, MODEL_GUID, NULL, &cb, 0, 1);
  fmi2Component b = fmi2Instantiate("b", fmi2CoSimulation, MODEL_GUID, NULL, &cb, 0, 0);
  fmi2ValueReference vr[] = {0, 999, VR_Y};
  double v[3] = {0.5, 1.0, 0.0};
  fmi2FMUstate s = NULL, s2 = NULL;
  size_t size = 0; char* buf;
  int k, bad = 0;
  if (!a || !b || fmi2Instantiate("c", fmi2CoSimulation, "{x}", NULL, &cb, 0, 0) != NULL) return 1;
  bad += fmi2GetReal(a, vr, 1, v) != fmi2Error;
  bad += fmi2SetupExperiment(a, 0, 0.0, 0.0, 1, 1.0) != fmi2OK;
  bad += fmi2EnterInitializationMode(a) != fmi2OK;
  bad += fmi2SetReal(a, vr, 1, v) != fmi2OK;
  bad += fmi2SetReal(a, vr, 2, v) != fmi2Error;
  bad += fmi2GetReal(a, vr + 2, 1, v) != fmi2OK;
  bad += fmi2ExitInitializationMode(a) != fmi2OK;
  for (k = 0; k < 50; ++k) bad += fmi2DoStep(a, k * 0.01, 0.01, 1) != fmi2OK;
  bad += fmi2GetFMUstate(a, &s) != fmi2OK;
  bad += fmi2SerializedFMUstateSize(a, s, &size) != fmi2OK;
  buf = malloc(size);
  bad += fmi2SerializeFMUstate(a, s, (fmi2Byte*)buf, size) != fmi2OK;
  bad += fmi2SerializeFMUstate(a, s, (fmi2Byte*)buf, size - 1) != fmi2Error;
  bad += fmi2DeSerializeFMUstate(b, (fmi2Byte*)buf, size, &s2) != fmi2OK;
  bad += fmi2DeSerializeFMUstate(b, (fmi2Byte*)buf, size - 3, &s2) != fmi2Error;
  bad += fmi2SetFMUstate(b, s2) != fmi2OK;
  bad += fmi2SetFMUstate(b, NULL) != fmi2Error;
  bad += fmi2DoStep(b, 0.5, 0.01, 1) != fmi2OK;
  bad += fmi2DoStep(b, 0.2, 0.01, 1) != fmi2Error;
  bad += fmi2DoStep(b, 0.51, 1e6, 1) != fmi2Error;
  bad += fmi2GetDirectionalDerivative(b, NULL, 0, NULL, 0, NULL, NULL) != fmi2OK;
  bad += fmi2GetDirectionalDerivative(b, vr + 2, 1, vr, 1, v, v + 1) != fmi2OK;
  bad += fmi2GetDirectionalDerivative(b, vr, 1, vr + 2, 1, v, v + 1) != fmi2Error;
  bad += fmi2SetDebugLogging(b, 1, 0, NULL) != fmi2OK;
  bad += fmi2Reset(a) != fmi2OK;
  bad += fmi2FreeFMUstate(a, &s) != fmi2OK;
  bad += fmi2FreeFMUstate(b, &s2) != fmi2OK;
  bad += fmi2Terminate(b) != fmi2OK;
  fmi2FreeInstance(a); fmi2FreeInstance(b); fmi2FreeInstance(NULL);
  free(buf);
  printf("bad=%d\n", bad);
  return bad != 0;
}
