/*
 * Writes modelDescription.xml (FMI 2.0) to stdout from the variable table in
 * config.h, so the XML and the binary always agree on value references,
 * start values and ranges. Run by the build on the build machine.
 */
#include <stdio.h>
#include <string.h>

#include "config.h"

static const char *causality_name(int causality) {
    switch (causality) {
    case C_INDEPENDENT:
        return "independent";
    case C_INPUT:
        return "input";
    case C_OUTPUT:
        return "output";
    default:
        return "parameter";
    }
}

static const char *variability_name(int variability) {
    switch (variability) {
    case V_DISCRETE:
        return "discrete";
    case V_TUNABLE:
        return "tunable";
    case V_FIXED:
        return "fixed";
    default:
        return "continuous";
    }
}

static void print_escaped(const char *text) {
    for (const char *c = text; *c != '\0'; c++) {
        switch (*c) {
        case '&':
            fputs("&amp;", stdout);
            break;
        case '<':
            fputs("&lt;", stdout);
            break;
        case '>':
            fputs("&gt;", stdout);
            break;
        case '"':
            fputs("&quot;", stdout);
            break;
        default:
            putchar(*c);
        }
    }
}

static int next_index = 1;
static int output_indices[64];
static int n_outputs = 0;

static void open_variable(const char *name, int vr, int causality, int variability,
                          const char *description) {
    printf("    <ScalarVariable name=\"%s\" valueReference=\"%d\" causality=\"%s\" "
           "variability=\"%s\"",
           name, vr, causality_name(causality), variability_name(variability));
    if (causality == C_PARAMETER) {
        fputs(" initial=\"exact\"", stdout);
    } else if (causality == C_OUTPUT) {
        fputs(" initial=\"calculated\"", stdout);
    }
    fputs(" description=\"", stdout);
    print_escaped(description);
    fputs("\">\n", stdout);
    if (causality == C_OUTPUT) {
        output_indices[n_outputs++] = next_index;
    }
    next_index++;
}

static void print_real(const char *name, int vr, int causality, int variability, double start,
                       double min, double max, const char *unit, const char *description) {
    open_variable(name, vr, causality, variability, description);
    fputs("      <Real", stdout);
    if (strcmp(unit, "1") != 0) {
        printf(" unit=\"%s\"", unit);
    }
    if (min > NO_MIN) {
        printf(" min=\"%.16g\"", min);
    }
    if (max < NO_MAX) {
        printf(" max=\"%.16g\"", max);
    }
    if (causality == C_PARAMETER || causality == C_INPUT) {
        printf(" start=\"%.16g\"", start);
    }
    fputs("/>\n    </ScalarVariable>\n", stdout);
}

static void print_boolean(const char *name, int vr, int causality, int variability, int start,
                          const char *description) {
    open_variable(name, vr, causality, variability, description);
    if (causality == C_PARAMETER || causality == C_INPUT) {
        printf("      <Boolean start=\"%s\"/>\n", start ? "true" : "false");
    } else {
        fputs("      <Boolean/>\n", stdout);
    }
    fputs("    </ScalarVariable>\n", stdout);
}

int main(void) {
    printf("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
           "<fmiModelDescription fmiVersion=\"2.0\" modelName=\"%s\" guid=\"%s\"\n"
           "  description=\"Powered-wheelchair dynamics: first-order velocity lags (Teodorescu, "
           "Zhang and Carlson, eqs. 3-4), admissible ellipse, reversal braking, holding brake, "
           "slope, planar kinematics\"\n"
           "  version=\"%s\" generationTool=\"fmu/src/gen_model_description.c\"\n"
           "  variableNamingConvention=\"flat\" numberOfEventIndicators=\"0\">\n",
           MODEL_NAME, INSTANTIATION_TOKEN, MODEL_VERSION);
    printf("  <CoSimulation modelIdentifier=\"%s\" canHandleVariableCommunicationStepSize=\"true\" "
           "canGetAndSetFMUstate=\"true\" canSerializeFMUstate=\"true\" "
           "canNotUseMemoryManagementFunctions=\"false\"/>\n",
           MODEL_IDENTIFIER);
    fputs("  <UnitDefinitions>\n"
          "    <Unit name=\"m\"><BaseUnit m=\"1\"/></Unit>\n"
          "    <Unit name=\"m/s\"><BaseUnit m=\"1\" s=\"-1\"/></Unit>\n"
          "    <Unit name=\"rad\"><BaseUnit rad=\"1\"/></Unit>\n"
          "    <Unit name=\"rad/s\"><BaseUnit rad=\"1\" s=\"-1\"/></Unit>\n"
          "    <Unit name=\"s\"><BaseUnit s=\"1\"/></Unit>\n"
          "  </UnitDefinitions>\n"
          "  <LogCategories>\n"
          "    <Category name=\"logEvents\" description=\"Holding brake and reversal braking "
          "changes\"/>\n"
          "    <Category name=\"logStatusError\" description=\"Refused calls and bad "
          "input\"/>\n"
          "  </LogCategories>\n",
          stdout);
    printf("  <DefaultExperiment startTime=\"0\" stopTime=\"10\" stepSize=\"%g\"/>\n",
           DEFAULT_STEP_SIZE);
    fputs("  <ModelVariables>\n", stdout);
#define PRINT_REAL(field, vr, causality, variability, start, min, max, unit, desc) \
    print_real(#field, vr, causality, variability, start, min, max, unit, desc);
    CHAIR_REAL_VARIABLES(PRINT_REAL)
#undef PRINT_REAL
#define PRINT_BOOL(field, vr, causality, variability, start, desc) \
    print_boolean(#field, vr, causality, variability, start, desc);
    CHAIR_BOOLEAN_VARIABLES(PRINT_BOOL)
#undef PRINT_BOOL
    fputs("  </ModelVariables>\n  <ModelStructure>\n    <Outputs>\n", stdout);
    for (int i = 0; i < n_outputs; i++) {
        printf("      <Unknown index=\"%d\"/>\n", output_indices[i]);
    }
    fputs("    </Outputs>\n    <InitialUnknowns>\n", stdout);
    for (int i = 0; i < n_outputs; i++) {
        printf("      <Unknown index=\"%d\"/>\n", output_indices[i]);
    }
    fputs("    </InitialUnknowns>\n  </ModelStructure>\n</fmiModelDescription>\n", stdout);
    return 0;
}
