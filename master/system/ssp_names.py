"""The names of the SSP 1.0 and OSP formats that the system files' reader and writers share."""
from __future__ import annotations

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    # OMSimulator's vendor annotations (org.openmodelica), the namespace its own exports declare
    "oms": "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd",
}
OSP_CONFIG_NS = "http://opensimulationplatform.com/MSMI/OSPSystemStructure"
OSP_ANNOTATION_TYPE = "com.opensimulationplatform"
OMS_ANNOTATION_TYPE = "org.openmodelica"
TYPES = ("Real", "Integer", "Boolean")
