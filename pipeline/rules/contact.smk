# Contact laws (Ch. 2-3) and the packing solver (Ch. 1.2): curves of the report; the
# elasto-plastic die compaction of issue 25, sized by config["packing"]["plastic"].
from pipeline.workflow import COMPAX


rule contact_figures:
    output:
        directory(f"{RESULTS}/contact"),
    log:
        f"{RESULTS}/logs/contact.log",
    params:
        args=lambda wc, output: ["contact-figures", "--out", output[0]],
    shell:
        COMPAX


rule packing_figures:
    output:
        directory(f"{RESULTS}/packing"),
    log:
        f"{RESULTS}/logs/packing.log",
    params:
        args=lambda wc, output: ["packing-figures", "--out", output[0]],
    shell:
        COMPAX


rule plastic_compaction:
    output:
        directory(f"{RESULTS}/packing_plastic"),
    log:
        f"{RESULTS}/logs/packing_plastic.log",
    params:
        args=lambda wc, output: [
            "plastic-compaction", "--out", output[0], "--no-progress",
            *(arg for key, value in config["packing"]["plastic"].items()
              for arg in (f"--{key.replace('_', '-')}", str(value))),
        ],
    shell:
        COMPAX
