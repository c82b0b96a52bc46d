"""The paper's published numbers (Singh & Raisinghani), for side-by-side tables.

Read from the OCR copy, with the signs reconstructed: the true values
with the signs of the physics and of the text (case III flips the sign of Cnda) and of
Table 2, which is printed with signs; estimates with the sign of the true value except
where Table 2's arithmetic fixes them (case II Cyda = -0.0301 - (-0.1209) = +0.0908,
case III Cyda = -0.0362; case II Cnda = 0.0142 - 0.0557 = -0.0415, case III Cnda =
+0.0151: case III flips its sign). Case I recovers the truth with zero bounds at zero
noise. Bounds are Cramer-Rao bounds as printed (noise level not stated for II/III).
"""

TABLE1_TRUE = {
    "Cyb": -0.3702, "Cyp": -0.0400, "Cydr": 0.0970, "Cyda": 0.0, "Clb": -0.2152,
    "Clp": -0.4540, "Clr": 0.2550, "Cldr": 0.0383, "Clda": 0.2590, "Cnb": 0.1488,
    "Cnp": -0.0452, "Cnr": -0.2700, "Cndr": -0.0720, "Cnda": -0.0250,
}

#: (estimate, bound) per derivative, Lambda = 30 deg.
TABLE1_CASE2 = {
    "Cyb": (-0.4003, 0.0128), "Cyp": (-0.2087, 0.0344), "Cydr": (0.0856, 0.0086),
    "Cyda": (0.0908, 0.0164), "Clb": (-0.2124, 0.0054), "Clp": (-0.4652, 0.0129),
    "Clr": (0.1281, 0.0110), "Cldr": (0.0376, 0.0031), "Clda": (0.2533, 0.0059),
    "Cnb": (0.1481, 0.0007), "Cnp": (-0.0047, 0.0025), "Cnr": (-0.1432, 0.0034),
    "Cndr": (-0.0714, 0.0010), "Cnda": (-0.0415, 0.0012),
}
TABLE1_CASE3 = {
    "Cyb": (-0.3999, 0.0115), "Cyp": (-0.1964, 0.0309), "Cydr": (0.0880, 0.0078),
    "Cyda": (-0.0362, 0.0147), "Clb": (-0.2116, 0.0061), "Clp": (-0.4661, 0.0146),
    "Clr": (0.1407, 0.0126), "Cldr": (0.0366, 0.0035), "Clda": (0.2396, 0.0068),
    "Cnb": (0.1476, 0.0008), "Cnp": (-0.0070, 0.0028), "Cnr": (-0.1462, 0.0038),
    "Cndr": (-0.0721, 0.0011), "Cnda": (0.0151, 0.0014),
}

#: Table 2: equivalent aileron derivatives, true and estimated (cases II, III).
TABLE2 = {
    "Cyda": {"true": -0.1209, "II": -0.0301, "III": -0.0362},
    "Clda": {"true": 0.2440, "II": 0.2383, "III": 0.2396},
    "Cnda": {"true": 0.0307, "II": 0.0142, "III": 0.0151},
}

#: Table 3: % change of the estimates between two input forms, 5 % noise.
TABLE3 = {
    "I": {"Cyb": 0.01, "Cydr": 0.02, "Cnb": 0.05, "Clr": 0.00, "Cnr": 0.04, "Clp": 0.00,
          "Cnp": 0.11, "Clda": 0.03, "Cnda": 0.12},
    "II": {"Cyb": 11.7, "Cydr": 13.5, "Cnb": 8.40, "Clr": 8.10, "Cnr": 9.90, "Clp": 7.60,
           "Cnp": 78.9, "Clda": 2.40, "Cnda": 22.1},
    "III": {"Cyb": 11.5, "Cydr": 11.6, "Cnb": 4.10, "Clr": 15.7, "Cnr": 6.60, "Clp": 9.10,
            "Cnp": 82.6, "Clda": 4.30, "Cnda": 44.4},
}
