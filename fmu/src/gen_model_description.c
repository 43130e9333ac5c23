/*
 * Writes modelDescription.xml to stdout from the variable table in config.h,
 * so the XML and the binary always agree on value references, start values
 * and ranges. Run by the build on the build machine:
 *     gen_model_description 2   FMI 2.0 Co-Simulation
 *     gen_model_description 3   FMI 3.0 Co-Simulation
 */
#include <stdio.h>
#include <string.h>

#include "config.h"

static const char *causality_name(int causality)
{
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

static const char *variability_name(int variability)
{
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

static void print_escaped(const char *text)
{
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

static int fmi_version = 2;
static int next_index = 1;
/* FMI 2 lists outputs by 1-based index, FMI 3 by value reference. */
static int output_ids[64];
static int n_outputs = 0;

static void open_variable(const char *name, int vr, int causality, int variability,
                          const char *description)
{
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
        output_ids[n_outputs++] = next_index;
    }
    next_index++;
}

/* FMI 3: one element per variable, attributes on it. */
static void print_fmi3_variable(const char *type, const char *name, int vr, int causality,
                                int variability, const char *description)
{
    printf("    <%s name=\"%s\" valueReference=\"%d\" causality=\"%s\" variability=\"%s\"", type,
           name, vr, causality_name(causality), variability_name(variability));
    if (causality == C_PARAMETER) {
        fputs(" initial=\"exact\"", stdout);
    } else if (causality == C_OUTPUT) {
        fputs(" initial=\"calculated\"", stdout);
        output_ids[n_outputs++] = vr;
    }
    fputs(" description=\"", stdout);
    print_escaped(description);
    putchar('"');
}

static void print_real(const char *name, int vr, int causality, int variability, double start,
                       double min, double max, const char *unit, const char *description)
{
    if (fmi_version == 3) {
        print_fmi3_variable("Float64", name, vr, causality, variability, description);
    } else {
        open_variable(name, vr, causality, variability, description);
        fputs("      <Real", stdout);
    }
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
    fputs(fmi_version == 3 ? "/>\n" : "/>\n    </ScalarVariable>\n", stdout);
}

static void print_boolean(const char *name, int vr, int causality, int variability, int start,
                          const char *description)
{
    if (fmi_version == 3) {
        print_fmi3_variable("Boolean", name, vr, causality, variability, description);
        if (causality == C_PARAMETER || causality == C_INPUT) {
            printf(" start=\"%s\"", start ? "true" : "false");
        }
        fputs("/>\n", stdout);
        return;
    }
    open_variable(name, vr, causality, variability, description);
    if (causality == C_PARAMETER || causality == C_INPUT) {
        printf("      <Boolean start=\"%s\"/>\n", start ? "true" : "false");
    } else {
        fputs("      <Boolean/>\n", stdout);
    }
    fputs("    </ScalarVariable>\n", stdout);
}

static void print_header(void)
{
    printf("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
           "<fmiModelDescription fmiVersion=\"%s\" modelName=\"%s\" %s=\"%s\"\n"
           "  description=\"Powered-wheelchair dynamics: first-order velocity lags (Teodorescu, "
           "Zhang and Carlson, eqs. 3-4), admissible ellipse, reversal braking, holding brake, "
           "slope, planar kinematics\"\n"
           "  version=\"%s\" generationTool=\"fmu/src/gen_model_description.c\"\n"
           "  variableNamingConvention=\"flat\"%s>\n",
           fmi_version == 3 ? "3.0" : "2.0", MODEL_NAME,
           fmi_version == 3 ? "instantiationToken" : "guid", INSTANTIATION_TOKEN, MODEL_VERSION,
           fmi_version == 3 ? "" : " numberOfEventIndicators=\"0\"");
    if (fmi_version == 3) {
        printf("  <CoSimulation modelIdentifier=\"%s\" "
               "canHandleVariableCommunicationStepSize=\"true\" canGetAndSetFMUState=\"true\" "
               "canSerializeFMUState=\"true\" hasEventMode=\"false\"/>\n",
               MODEL_IDENTIFIER);
    } else {
        printf("  <CoSimulation modelIdentifier=\"%s\" "
               "canHandleVariableCommunicationStepSize=\"true\" canGetAndSetFMUstate=\"true\" "
               "canSerializeFMUstate=\"true\" canNotUseMemoryManagementFunctions=\"false\"/>\n",
               MODEL_IDENTIFIER);
    }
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
}

int main(int argc, char **argv)
{
    if (argc != 2 || (strcmp(argv[1], "2") != 0 && strcmp(argv[1], "3") != 0)) {
        fputs("usage: gen_model_description 2|3 (the FMI version)\n", stderr);
        return 2;
    }
    fmi_version = argv[1][0] - '0';
    print_header();
    fputs("  <ModelVariables>\n", stdout);
#define PRINT_REAL(field, vr, causality, variability, start, min, max, unit, desc)                 \
    print_real(#field, vr, causality, variability, start, min, max, unit, desc);
    CHAIR_REAL_VARIABLES(PRINT_REAL)
#undef PRINT_REAL
#define PRINT_BOOL(field, vr, causality, variability, start, desc)                                 \
    print_boolean(#field, vr, causality, variability, start, desc);
    CHAIR_BOOLEAN_VARIABLES(PRINT_BOOL)
#undef PRINT_BOOL
    fputs("  </ModelVariables>\n  <ModelStructure>\n", stdout);
    if (fmi_version == 3) {
        for (int i = 0; i < n_outputs; i++) {
            printf("    <Output valueReference=\"%d\"/>\n", output_ids[i]);
        }
        for (int i = 0; i < n_outputs; i++) {
            printf("    <InitialUnknown valueReference=\"%d\"/>\n", output_ids[i]);
        }
    } else {
        fputs("    <Outputs>\n", stdout);
        for (int i = 0; i < n_outputs; i++) {
            printf("      <Unknown index=\"%d\"/>\n", output_ids[i]);
        }
        fputs("    </Outputs>\n    <InitialUnknowns>\n", stdout);
        for (int i = 0; i < n_outputs; i++) {
            printf("      <Unknown index=\"%d\"/>\n", output_ids[i]);
        }
        fputs("    </InitialUnknowns>\n", stdout);
    }
    fputs("  </ModelStructure>\n</fmiModelDescription>\n", stdout);
    return 0;
}
